"""random_electrode: generated overlapping-grain electrodes through the image path."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from ekflow.scenes import SCENES, ParameterError, porous_media, run_scene
from ekflow.scenes.random_electrode import electrode_image
from solver.flow.lagrangian import DISORDER_LIMIT


def test_a_realisation_is_reproducible_and_near_its_porosity() -> None:
    first, second = electrode_image(2, 48, 0.7, 0.08, 5), electrode_image(2, 48, 0.7, 0.08, 5)
    assert np.array_equal(first, second)
    assert (first == 0).mean() == pytest.approx(0.7, abs=0.03)
    assert not np.array_equal(first, electrode_image(2, 48, 0.7, 0.08, 6))


def test_a_small_electrode_runs_and_reports_its_transport_coefficients() -> None:
    _, result = run_scene("random_electrode", {"size": 24, "porosity": 0.7, "grain_radius": 0.1, "zeta": -2.0, "E": 0.1, "t_end": 0.5})
    assert result.status == "ok", result.reason
    d = result.diagnostics
    assert 0 < d["permeability"] < 1 / 12  # below a slit as wide as the image
    assert d["formation_factor"] > 1 / d["porosity"]  # tortuous: more than a straight pore's 1/porosity
    assert d["electroosmotic_mobility"] > 0  # zeta < 0: the field drives the fluid along +E


def test_a_realisation_without_a_pore_path_is_a_failed_run_with_the_reason() -> None:
    _, result = run_scene("random_electrode", {"size": 16, "porosity": 0.1, "grain_radius": 0.15, "seed": 1, "zeta": 0.0, "E": 0.0})
    assert result.status == "failed" and "no connected pore path along the x axis" in result.reason


def test_grains_below_one_voxel_are_refused() -> None:
    with pytest.raises(ParameterError, match="grain_radius"):
        SCENES["random_electrode"].resolve({"size": 16, "grain_radius": 0.03})


# --- the Lagrangian frame ---------------------------------------------------------------------

#: A small electrode: 16² voxels, refine 2 (1024 particles).
SMALL = {"size": 16, "porosity": 0.7, "grain_radius": 0.1, "seed": 2}


def test_the_frame_sets_the_smoothing_length_and_method_and_a_steady_lagrangian_run_is_refused() -> None:
    scene = SCENES["random_electrode"]
    eulerian, lagrangian = scene.resolve({}), scene.resolve({"frame": "lagrangian"})
    assert (eulerian["h_per_dx"], eulerian["method"]) == (1.0, "steady")
    assert (lagrangian["h_per_dx"], lagrangian["method"]) == (1.6, "march")
    assert lagrangian["wall_layer"] == 0.5 and lagrangian["shifting"] is True
    with pytest.raises(ParameterError, match="method march") as error:
        scene.resolve({"frame": "lagrangian", "method": "steady"})
    assert "\n" not in str(error.value)


def test_a_charged_lagrangian_run_solves_pb_per_configuration_and_keeps_half_a_spacing_off_the_solid() -> None:
    _, result = run_scene("random_electrode", {**SMALL, "frame": "lagrangian", "zeta": -2.0, "E": 0.5, "t_end": 0.1})
    assert result.status == "ok", result.reason
    d = result.diagnostics
    spacing = 1.0 / (16 * 2)
    assert d["pb_solves"] == d["configurations"] + 1
    assert d["min_wall_distance"] >= 0.5 * spacing * (1.0 - 1e-9)
    assert d["electroosmotic_mobility"] > 0 and d["permeability"] > 0


def test_lagrangian_permeability_is_within_two_percent_of_the_eulerian_at_the_same_image_and_smoothing_length() -> None:
    """Uncharged, h 1.0 dx both, t_end 1 (100 steps of 0.01 Re): measured 0.6 % above the Eulerian steady.

    At the frame's default h 1.6 dx the gap to the Eulerian default (1.0) is the smoothing
    length's own: 15.6 % at refine 2, 5.3 % at refine 4, while each frame at h 1.6 is within
    0.3 % of the other (docs/validation.md).
    """
    common = {**SMALL, "zeta": 0.0, "E": 0.0, "h_per_dx": 1.0}
    _, eulerian = run_scene("random_electrode", common)
    _, lagrangian = run_scene("random_electrode", {**common, "frame": "lagrangian", "t_end": 1.0})
    assert eulerian.status == "ok" and lagrangian.status == "ok", lagrangian.reason
    k_e, k_l = eulerian.diagnostics["permeability"], lagrangian.diagnostics["permeability"]
    assert k_l == pytest.approx(k_e, rel=0.02)
    assert lagrangian.diagnostics["min_wall_distance"] >= 0.5 / 32 * (1.0 - 1e-9)


def test_a_3d_electrode_runs_in_the_lagrangian_frame() -> None:
    parameters = {"dim": 3, "size": 8, "porosity": 0.7, "grain_radius": 0.2, "refine": 2, "zeta": -2.0, "E": 0.5, "t_end": 0.03}
    _, result = run_scene("random_electrode", {**parameters, "frame": "lagrangian"})
    assert result.status == "ok", result.reason
    d = result.diagnostics
    assert d["pb_solves"] == d["configurations"] + 1
    assert d["min_wall_distance"] >= 0.5 / 16 * (1.0 - 1e-9)
    assert d["flow_rate"] > 0


#: The charged 3D image of ``benchmarks/lagrangian_walls.py --images``: κ 20 at 16 particles per
#: unit length (κ dx = 1.25), electro-osmosis alone; 50 steps on the lattice, then moving.
CHARGED_3D = {"dim": 3, "size": 8, "grain_radius": 0.2, "body_force": 0.0, "frame": "lagrangian", "t_end": 0.8}


def test_a_charged_3d_image_moves_past_where_the_plain_frame_ends_and_keeps_its_first_layer_apart(monkeypatch: pytest.MonkeyPatch) -> None:
    """With the frame's plain shift and no clean-up the run ends at t 0.74 (disorder 0.31); with them it goes on.

    The clean-up holds the defect next to the solid at its target, and no two fluid particles
    end closer than 0.3 spacings (the plain shift pairs them to 0.001 spacings by t 2).
    """
    dataset, result = run_scene("random_electrode", CHARGED_3D)
    assert result.status == "ok", result.reason
    d = result.diagnostics
    assert d["cleanup_steps"] > 0 and d["largest_projection_defect"] > DISORDER_LIMIT
    fluid = dataset["kind"].values == 0
    points = np.mod(np.stack([dataset[axis].values[fluid] for axis in ("x", "y", "z")], axis=1), 1.0)
    gap, _ = cKDTree(points, boxsize=1.0).query(points, k=2)
    assert gap[:, 1].min() > 0.3 / 16
    monkeypatch.setattr(porous_media, "IMAGE_PAIRING", 0.0)
    monkeypatch.setattr(porous_media, "IMAGE_CLEANUP_ITERATIONS", 0)
    _, plain = run_scene("random_electrode", CHARGED_3D)
    assert plain.status == "diverged" and plain.reason.startswith("particle disorder"), plain.reason
