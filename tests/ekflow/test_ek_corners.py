"""ek_corners: the seed's benchmark, gravity-driven flow past four charged corner blocks.

There is no exact solution; what is checked is what the coupling must guarantee:

- well-balanced: with E = 0 the double layer's force -ρ_e ∇ψ = ∇Π is a pure gradient, folded
  into the pressure, so the velocity equals the uncharged channel's (ζ = 0) while ψ, the
  charge and the reported pressure p = p̃ + Π differ;
- with E ≠ 0 the force (1/Re) E ρ_e ê_y changes the flow visibly, and the change converges
  under refinement (observed order from three resolutions).
"""

import math

import numpy as np
import pytest

from ekflow.scenes import run_scene


def corners(**overrides):
    dataset, result = run_scene("ek_corners", {"nx": 24, "t_end": 0.1, **overrides})
    assert result.status == "ok", result.reason
    return dataset


def test_without_a_field_the_potential_leaves_the_velocity_alone():
    """ζ = -4, E = 0 against ζ = 0, E = 0: u and v agree to 1e-6 relative; ψ, charge and p do not."""
    charged, uncharged = corners(zeta=-4.0, E=0.0), corners(zeta=0.0, E=0.0)
    fluid = charged["kind"].values == 0
    speed = np.abs(uncharged["v"].values[fluid]).max()
    for component in ("u", "v"):
        assert np.abs(charged[component].values - uncharged[component].values).max() <= 1e-6 * speed
    assert int(charged["newton_iterations"]) > 0 and int(uncharged["newton_iterations"]) == 0, "PB only where charged"
    assert np.abs(charged["psi"].values[fluid]).max() > 1.0 and np.all(uncharged["psi"].values == 0.0)
    assert float(charged["total_charge"]) > 0.0, "negative blocks attract a positive double layer"
    assert np.abs(charged["p"].values[fluid] - uncharged["p"].values[fluid]).max() > 1.0, "osmotic pressure is reported"


def test_an_applied_field_changes_the_flow_and_the_change_converges():
    """Δ(nx) = Q(ζ = -4, E = 0.1) - Q(ζ = 0, E = 0.1) at nx = 16, 32, 64 (κ = 10).

    Measured with the steady solve (the default): Δ = 0.1172, 0.1142, 0.1125 against
    Q(ζ = 0) ≈ -0.106 (the field nearly cancels gravity); successive differences fall by 1.8
    (order 0.85, limited by the blocks' re-entrant corners and the first-order wall layer of ψ
    at κ dx ≈ 0.6). Marched to t_end = 0.5 instead: 0.1189, 0.1146, 0.1126, not yet steady.
    """
    change, base = [], []
    for nx in (16, 32, 64):
        flow = {zeta: float(corners(nx=nx, zeta=zeta, E=0.1, kappa=10.0, t_end=0.5)["flow_rate"]) for zeta in (-4.0, 0.0)}
        change.append(flow[-4.0] - flow[0.0])
        base.append(flow[0.0])
    assert all(abs(c) > 0.5 * abs(b) for c, b in zip(change, base)), "the potential visibly changes the flow"
    first, second = abs(change[1] - change[0]), abs(change[2] - change[1])
    order = math.log2(first / second)
    assert order >= 0.8, f"observed order {order:.2f} of the change"


def test_the_field_direction_sets_the_sign_of_the_change():
    """Helmholtz–Smoluchowski: U_HS = -ζE > 0 for ζ < 0, E > 0 pushes along +y, against gravity."""
    up, down = corners(E=0.1), corners(E=-0.1)
    uncharged = float(corners(zeta=0.0)["flow_rate"])
    assert float(up["flow_rate"]) > uncharged > float(down["flow_rate"])
    assert float(up["helmholtz_smoluchowski_velocity"]) == pytest.approx(0.4)


# --- the Lagrangian frame: fluid particles that move past the fixed walls and blocks ---------


def lagrangian(**overrides):
    """A Lagrangian run at nx 16 (κ 10, E 0.1 unless overridden), to the default t_end 0.5."""
    dataset, result = run_scene("ek_corners", {"nx": 16, "frame": "lagrangian", "kappa": 10.0, "E": 0.1, **overrides})
    assert result.status == "ok", result.reason
    return dataset


def test_the_frame_picks_the_method_and_refuses_a_steady_lagrangian_run():
    from ekflow.scenes import SCENES
    from ekflow.scenes.parameters import ParameterError

    scene = SCENES["ek_corners"]
    assert scene.resolve({})["method"] == "steady" and scene.resolve({})["h_per_dx"] == 1.0
    moving = scene.resolve({"frame": "lagrangian"})
    assert moving["method"] == "march" and moving["h_per_dx"] == 1.6
    with pytest.raises(ParameterError, match="marches"):
        scene.resolve({"frame": "lagrangian", "method": "steady"})


def test_the_moving_surfaces_are_the_carved_ones():
    """corner_surfaces (planes and periodic WallBoxes) give the distances the lattice was carved with, fluid and solid."""
    from ekflow.scenes.ek_corners import corner_geometry, corner_surfaces
    from ekflow.scenes.electrokinetics import surface_distance

    box, dx, geometry = corner_geometry(24, 0.25, 3.2)
    distance = surface_distance(geometry.points, corner_surfaces(box, 0.25))
    np.testing.assert_allclose(np.abs(distance), geometry.surface_distance, atol=1e-12)
    np.testing.assert_array_equal(distance > 0, geometry.fluid)


def test_lagrangian_particles_move_and_stay_half_a_spacing_off_every_surface():
    """PB is solved once per configuration the frame builds, plus once where the particles end; none within ½ dx of a wall or block."""
    from ekflow.scenes.ek_corners import corner_geometry, corner_surfaces
    from ekflow.scenes.electrokinetics import surface_distance

    run = lagrangian(t_end=2.0)  # the charged flow is slow (max speed 0.07): long enough to move past 1 dx
    fluid = run["kind"].values == 0
    points = np.stack([run["x"].values, run["y"].values], axis=1)
    box, dx, geometry = corner_geometry(16, 0.25, 3.2)
    distance = surface_distance(points[fluid], corner_surfaces(box, 0.25))
    assert distance.min() >= 0.5 * dx * (1 - 1e-9) and float(run["min_wall_distance"]) >= 0.5 * dx * (1 - 1e-9)
    moved = np.abs(points - geometry.points)[fluid]
    assert np.minimum(moved, 1.0 - moved).max() > 0.5 * dx, "the fluid particles moved"
    assert int(run["wall_layer_moves"]) > 0, "the wall layer was needed"
    assert int(run["pb_solves"]) == int(run["configurations"]) + 1
    assert int(run["pb_hierarchy_builds"]) >= 1 and int(run["lattice_steps"]) >= 1
    assert int(run["newton_iterations"]) >= int(run["pb_solves"]) - 1, "Newton from the last psi: about one step a solve"


def test_lagrangian_without_a_field_solves_pb_once_and_the_flow_ignores_the_potential():
    """E = 0: the double layer's force is a gradient in the pressure, so the moving particles follow the uncharged paths exactly."""
    charged, uncharged = lagrangian(E=0.0, zeta=-4.0), lagrangian(E=0.0, zeta=0.0)
    assert int(charged["pb_solves"]) == 1 and int(uncharged["pb_solves"]) == 0
    for name in ("x", "y", "u", "v"):
        np.testing.assert_allclose(charged[name].values, uncharged[name].values, rtol=0, atol=1e-9)
    fluid = charged["kind"].values == 0
    assert np.abs(charged["psi"].values[fluid]).max() > 1.0 and np.all(uncharged["psi"].values == 0.0)


def test_lagrangian_flow_rate_change_by_the_potential_is_the_eulerian_one():
    """Δ = Q(ζ = -4) - Q(ζ = 0) at κ 10, E 0.1, nx 16: Lagrangian (h 1.6 dx, t_end 0.5) against Eulerian (h 1.0 dx, steady).

    Measured: 0.12158 against 0.11718 (3.8 %); nx 32: 0.11624 against 0.11419 (1.8 %); nx 64:
    0.11365 against 0.11254 (1.0 %): the frames approach each other as the resolution does.
    """
    change = {}
    for frame in ("eulerian", "lagrangian"):
        overrides = {"frame": frame, "E": 0.1, "kappa": 10.0} if frame == "eulerian" else {}
        flow = {zeta: float((corners(nx=16, zeta=zeta, **overrides) if frame == "eulerian" else lagrangian(zeta=zeta))["flow_rate"]) for zeta in (-4.0, 0.0)}
        change[frame] = flow[-4.0] - flow[0.0]
    assert change["lagrangian"] == pytest.approx(change["eulerian"], rel=0.05)
