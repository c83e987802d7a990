"""li_air_pore: electrolyte flow through a periodic cell of Li₂O₂-coated carbon grains.

No exact solution; the checks are the ones a battery model must pass, and the Lagrangian frame's:

- deposits narrow the pore: at fixed gravity, field and ζ the flow rate (superficial velocity)
  falls monotonically as ``deposit_fraction`` grows, and so does the permeability;
- the electro-osmotic contribution (flow rate minus that of gravity alone) changes sign with ζ;
  f is odd in ψ and ψ(-ζ) = -ψ(ζ), so it is exactly antisymmetric for the nonlinear model;
- ``frame lagrangian``: the electrolyte particles move and stay half a spacing off the grains,
  PB is solved once per configuration plus once (once with E = 0), and flow rate, electro-osmotic
  part and permeability agree with the Eulerian frame's within the measured difference.
"""

import numpy as np
import pytest

from ekflow.scenes import run_scene
from ekflow.scenes.li_air_pore import coated_radius


def pore(**overrides):
    dataset, result = run_scene("li_air_pore", {"nx": 32, "t_end": 0.1, **overrides})
    assert result.status == "ok", result.reason
    return dataset


def test_the_coating_fills_the_requested_share_of_the_pore():
    """2π(R² - R_c²) = φ_d (1 - 2πR_c²): R_c = 0.2, φ_d = 0.3 gives R = 0.28566."""
    radius = coated_radius(0.2, 0.3)
    assert abs(2 * np.pi * (radius**2 - 0.04) - 0.3 * (1 - 2 * np.pi * 0.04)) < 1e-12


def test_deposits_lower_the_flow_rate_monotonically():
    """deposit_fraction 0, 0.1, 0.2, 0.3, 0.4 at ζ = -2, E = 0.2: flow rate and permeability fall."""
    runs = [pore(deposit_fraction=fraction) for fraction in (0.0, 0.1, 0.2, 0.3, 0.4)]
    flow = np.array([float(run["flow_rate"]) for run in runs])
    permeability = np.array([float(run["permeability"]) for run in runs])
    porosity = np.array([float(run["porosity"]) for run in runs])
    assert np.all(np.diff(porosity) < 0)
    assert np.all(np.diff(flow) < 0), flow
    assert np.all(np.diff(permeability) < 0), permeability
    assert np.all(flow > 0)


def test_the_electroosmotic_part_changes_sign_with_zeta():
    """ζ = ±2 with E = 0.2: equal and opposite electro-osmotic flow rates, the same gravity part."""
    negative, positive = pore(zeta=-2.0), pore(zeta=2.0)
    eo_negative, eo_positive = float(negative["flow_rate_electroosmotic"]), float(positive["flow_rate_electroosmotic"])
    assert eo_negative > 0 > eo_positive, "U_HS = -ζE"
    assert abs(eo_negative + eo_positive) <= 1e-6 * abs(eo_negative)
    assert float(negative["flow_rate_gravity"]) == float(positive["flow_rate_gravity"])
    assert float(negative["total_charge"]) == -float(positive["total_charge"])


# --- the Lagrangian frame: electrolyte particles that move past the fixed grain particles ------

@pytest.fixture(scope="module")
def moving():
    """Lagrangian and Eulerian runs at nx 16 (defaults: ζ -2, κ 20, E 0.2, deposit 0.2, t_end 0.5), with and without the field."""
    runs = {}
    for frame in ("lagrangian", "eulerian"):
        for field in (0.2, 0.0):
            dataset, result = run_scene("li_air_pore", {"nx": 16, "frame": frame, "E": field})
            assert result.status == "ok", result.reason
            runs[frame, field] = dataset
    return runs


def test_the_frame_picks_the_method_and_refuses_a_steady_lagrangian_run():
    from ekflow.scenes import SCENES
    from ekflow.scenes.parameters import ParameterError

    scene = SCENES["li_air_pore"]
    assert scene.resolve({})["method"] == "steady" and scene.resolve({})["h_per_dx"] == 1.0
    lagrangian = scene.resolve({"frame": "lagrangian"})
    assert lagrangian["method"] == "march" and lagrangian["h_per_dx"] == 1.6
    with pytest.raises(ParameterError, match="marches"):
        scene.resolve({"frame": "lagrangian", "method": "steady"})


def test_the_moving_grains_are_the_carved_ones():
    """pore_surfaces (two periodic WallCylinders) give the distances the lattice was carved with, fluid and solid."""
    from ekflow.scenes.electrokinetics import surface_distance
    from ekflow.scenes.li_air_pore import GRAIN_CENTRES, pore_surfaces
    from ekflow.scenes.solids import carve_solids, disc_distance
    from solver.box import Box
    from solver.particles import make_particles

    box, radius = Box.periodic_cube(1.0, 2), coated_radius(0.2, 0.3)
    particles = make_particles("cartesian", box, 24)
    grains = [disc_distance(centre, radius, (1.0, 1.0)) for centre in GRAIN_CENTRES]
    geometry = carve_solids(particles.points, box, particles.spacing, [lambda p: np.minimum(grains[0](p), grains[1](p))])
    distance = surface_distance(geometry.points, pore_surfaces(box, radius))
    np.testing.assert_allclose(np.abs(distance), geometry.surface_distance, atol=1e-12)
    np.testing.assert_array_equal(distance > 0, geometry.fluid)


def test_lagrangian_particles_move_and_stay_half_a_spacing_off_the_grains(moving):
    """E 0.2: PB once per configuration the frame builds plus once where the particles end; no electrolyte particle within ½ dx of a grain."""
    from ekflow.scenes.electrokinetics import surface_distance
    from ekflow.scenes.li_air_pore import pore_surfaces
    from solver.box import Box

    run, dx = moving["lagrangian", 0.2], 1.0 / 16
    fluid = run["kind"].values == 0
    points = np.stack([run["x"].values, run["y"].values], axis=1)
    distance = surface_distance(points[fluid], pore_surfaces(Box.periodic_cube(1.0, 2), float(run["coated_radius"])))
    assert distance.min() >= 0.5 * dx * (1 - 1e-9) and float(run["min_wall_distance"]) >= 0.5 * dx * (1 - 1e-9)
    start = moving["eulerian", 0.2]  # the same lattice electrolyte particles, in the same order, that stay put
    lattice = np.stack([start["x"].values, start["y"].values], axis=1)[start["kind"].values == 0]
    moved = np.abs(points[fluid] - lattice)
    assert np.minimum(moved, 1.0 - moved).max() > 0.5 * dx, "the electrolyte particles moved"
    assert int(run["wall_layer_moves"]) > 0, "the wall layer was needed"
    assert int(run["pb_solves"]) == int(run["configurations"]) + 1
    assert int(run["pb_hierarchy_builds"]) >= 1 and int(run["lattice_steps"]) >= 1


def test_lagrangian_without_a_field_solves_pb_once_and_is_the_gravity_only_run(moving):
    """E = 0: ψ once, at the end; its flow is the second (gravity-only) run of E 0.2, which starts from the same lattice in the same frame."""
    charged, still = moving["lagrangian", 0.2], moving["lagrangian", 0.0]
    assert int(still["pb_solves"]) == 1 and float(still["flow_rate_electroosmotic"]) == 0.0
    assert float(charged["flow_rate_gravity"]) == float(still["flow_rate"])
    fluid = still["kind"].values == 0
    assert np.abs(still["psi"].values[fluid]).max() > 0.5


def test_lagrangian_flow_rate_and_permeability_are_the_eulerian_ones(moving):
    """nx 16, Lagrangian (h 1.6 dx, t_end 0.5) against Eulerian (h 1.0 dx, steady); measured relative differences in the names.

    Measured at nx 16: flow rate 0.3753 against 0.3439 (9.1 %), permeability 2.870e-3 against
    2.612e-3 (9.9 %), electro-osmotic part 0.0882 against 0.0827 (6.7 %); at nx 32 4.6, 3.8,
    7.2 % (docs/validation.md).
    """
    lagrangian, eulerian = moving["lagrangian", 0.2], moving["eulerian", 0.2]
    for name in ("flow_rate", "permeability", "flow_rate_electroosmotic"):
        assert float(lagrangian[name]) == pytest.approx(float(eulerian[name]), rel=0.12), name
    assert float(moving["lagrangian", 0.0]["permeability"]) == pytest.approx(float(moving["eulerian", 0.0]["permeability"]), rel=0.12)
