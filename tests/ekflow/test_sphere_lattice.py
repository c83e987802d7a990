"""sphere_lattice: Stokes flow through cubic arrays of spheres against Zick & Homsy (1982).

The floors of the electrode issue (K within 2 % at nx <= 48, sc and bcc) are measured by
``python benchmarks/electrode.py spheres`` (minutes); these tests run coarse lattices only.
"""

from __future__ import annotations

import math

import pytest

from ekflow.scenes import SCENES, ParameterError, run_scene
from ekflow.scenes.sphere_lattice import CLOSE_PACKED, reference_drag, sphere_radius


def sangani_acrivos_sc(c: float) -> float:
    """Sangani & Acrivos (1982) dilute series for the sc array: 1/K = 1 - 1.7601 c^⅓ + c - 1.5593 c² + 3.9799 c^{8/3} - 3.0734 c^{10/3}."""
    return 1.0 / (1 - 1.7601 * c ** (1 / 3) + c - 1.5593 * c**2 + 3.9799 * c ** (8 / 3) - 3.0734 * c ** (10 / 3))


@pytest.mark.parametrize("fraction", [0.027, 0.064, 0.125])
def test_the_shipped_sc_table_agrees_with_the_dilute_series(fraction) -> None:
    assert reference_drag("sc", fraction) == pytest.approx(sangani_acrivos_sc(fraction), rel=2e-3)


def test_reference_is_missing_outside_the_table() -> None:
    assert math.isnan(reference_drag("fcc", 0.1)) and math.isnan(reference_drag("bcc", 0.6))
    # bcc drags more than sc at the same fraction (closer neighbours)
    assert reference_drag("bcc", 0.125) > reference_drag("sc", 0.125)


def test_sphere_volume_matches_the_solid_fraction() -> None:
    for arrangement, count in (("sc", 1), ("bcc", 2), ("fcc", 4)):
        a = sphere_radius(arrangement, 0.2)
        assert count * 4 / 3 * math.pi * a**3 == pytest.approx(0.2)


def test_touching_spheres_are_refused() -> None:
    with pytest.raises(ParameterError, match="solid_fraction"):
        SCENES["sphere_lattice"].resolve({"arrangement": "sc", "solid_fraction": 0.6})
    assert CLOSE_PACKED["bcc"] > 0.6 and SCENES["sphere_lattice"].resolve({"arrangement": "bcc", "solid_fraction": 0.6})


@pytest.mark.parametrize("arrangement, fraction, nx, tolerance", [("sc", 0.125, 16, 0.08), ("bcc", 0.125, 16, 0.08)])
def test_coarse_lattices_approach_zick_and_homsy(arrangement, fraction, nx, tolerance) -> None:
    _, result = run_scene("sphere_lattice", {"arrangement": arrangement, "solid_fraction": fraction, "nx": nx})
    assert result.status == "ok", result.reason
    assert result.diagnostics["drag_coefficient_error"] < tolerance
    assert result.diagnostics["reynolds_actual"] < 0.1  # Stokes flow


def test_the_lagrangian_frame_marches_by_default_and_refuses_a_steady_solve() -> None:
    scene = SCENES["sphere_lattice"]
    parameters = scene.resolve({"frame": "lagrangian"})
    assert parameters["method"] == "march" and parameters["h_per_dx"] == 1.6
    assert scene.resolve({})["method"] == "steady" and scene.resolve({})["h_per_dx"] == 1.0
    with pytest.raises(ParameterError, match="marches"):
        scene.resolve({"frame": "lagrangian", "method": "steady"})


#: sc, c 0.125, nx 12, both frames at h 1.6 dx marched to t 3 (three viscous times): K 3.704
#: on moving particles, 3.649 on fixed ones (1.5 % apart; 0.3 % at nx 10, 2.1 % at nx 16, 3.7 %
#: for bcc at nx 12), both below Zick & Homsy's 4.292 by the kernel's width at this
#: resolution (h = dx, steady: 4.041).
LAGRANGIAN_RUN = {"solid_fraction": 0.125, "nx": 12, "t_end": 3.0}
#: |K_lagrangian / K_eulerian - 1| allowed (measured 0.016).
FRAME_TOLERANCE = 0.03


@pytest.fixture(scope="module")
def lagrangian_and_eulerian():
    _, moving = run_scene("sphere_lattice", {**LAGRANGIAN_RUN, "frame": "lagrangian"})
    _, fixed = run_scene("sphere_lattice", {**LAGRANGIAN_RUN, "method": "march", "h_per_dx": 1.6})
    return moving, fixed


def test_moving_particles_keep_half_a_spacing_off_the_spheres(lagrangian_and_eulerian) -> None:
    moving, _ = lagrangian_and_eulerian
    assert moving.status == "ok", moving.reason
    dx = 1.0 / LAGRANGIAN_RUN["nx"]
    assert moving.diagnostics["min_wall_distance"] >= 0.5 * dx * (1.0 - 1e-9)
    assert moving.diagnostics["wall_layer_moves"] > 0  # the layer did hold particles off


def test_the_lagrangian_drag_follows_the_eulerian_one_at_the_same_smoothing_length(lagrangian_and_eulerian) -> None:
    moving, fixed = lagrangian_and_eulerian
    assert moving.status == "ok" and fixed.status == "ok"
    ratio = moving.diagnostics["drag_coefficient"] / fixed.diagnostics["drag_coefficient"]
    assert abs(ratio - 1.0) < FRAME_TOLERANCE
    assert moving.diagnostics["drag_coefficient_error_max"] >= moving.diagnostics["drag_coefficient_error"]
