"""The lid_driven_cavity scene against Ghia, Ghia & Shin (1982), Tables I and II.

The reference is tabulated, not analytic: u along x = 0.5 and v along y = 0.5 of the steady
flow at Re = 100 (their 129 × 129 solution); see ekflow/scenes/lid_driven_cavity.py for how
centreline values are interpolated from the particles.
"""

import numpy as np

from ekflow.scenes import run_scene
from ekflow.scenes.lid_driven_cavity import centreline, ghia_reference, scattered_centrelines


def test_re100_nx64_within_0_02_of_ghia() -> None:
    dataset, result = run_scene("lid_driven_cavity", {"nx": 64, "Re": 100})
    assert result.status == "ok"
    assert int(dataset["reached_steady"]) == 1
    assert float(dataset["ghia_max_error_u"]) <= 0.02
    assert float(dataset["ghia_max_error_v"]) <= 0.02
    lid = (dataset["y"] > 1) & (dataset["x"] > 0) & (dataset["x"] < 1)
    assert np.all(dataset["u"].values[lid.values] == 1.0)


def test_reference_table_and_centreline_interpolation() -> None:
    y, u = ghia_reference()[("u_vertical", 100)]
    assert y[0] == 0.0 and y[-1] == 1.0 and u[-1] == 1.0 and u.min() < -0.2
    # a linear field is interpolated exactly between the two particle columns at x = 0.5 ± dx/2
    dx = 1 / 8
    grid = (np.arange(8) + 0.5) * dx
    x, yy = (a.ravel() for a in np.meshgrid(grid, grid, indexing="ij"))
    along, values = centreline(2 * x + yy, yy, x, dx)
    np.testing.assert_allclose(values, 1.0 + along)


def test_lagrangian_cavity_nx20_stays_on_the_fluid_side_and_near_ghia() -> None:
    """Re 100, nx 20, to t 6: the moving particles stay half a spacing off the walls, the flow bounded.

    At this resolution the centrelines are within 0.05 of Ghia's (measured 0.035 at t 30;
    docs/validation.md gives nx 64).
    """
    dataset, result = run_scene("lid_driven_cavity", {"nx": 20, "Re": 100, "frame": "lagrangian", "t_end": 6.0})
    assert result.status == "ok", result.reason
    dx = 1 / 20
    assert float(dataset["min_wall_distance"]) >= 0.5 * dx * (1 - 1e-9)
    fluid = dataset["kind"].values == 0
    x, y = dataset["x"].values[fluid], dataset["y"].values[fluid]
    assert x.min() > 0 and x.max() < 1 and y.min() > 0 and y.max() < 1
    speed = np.hypot(dataset["u"].values[fluid], dataset["v"].values[fluid])
    assert speed.max() < 1.1
    assert float(dataset["ghia_max_error"]) <= 0.08
    # the particles moved: the fields are at their final positions, not on the lattice
    assert np.abs(x * 20 - 0.5 - np.round(x * 20 - 0.5)).max() > 0.1


def test_scattered_centrelines_are_exact_for_a_linear_field() -> None:
    rng = np.random.default_rng(3)
    points = rng.uniform(0.02, 0.98, (400, 2))
    velocity = np.stack([0.3 * points[:, 0] - 0.7 * points[:, 1], 0.2 + 0.5 * points[:, 0]], axis=1)
    y = np.linspace(0.1, 0.9, 9)
    u, v = scattered_centrelines(points, velocity, 1 / 20, y, y)
    np.testing.assert_allclose(u, 0.15 - 0.7 * y, atol=1e-12)
    np.testing.assert_allclose(v, 0.2 + 0.5 * y, atol=1e-12)


def test_the_disorder_measure_leaves_out_the_particles_near_the_lid_corners() -> None:
    from ekflow.scenes.geometry import wall_layers, walled_lattice
    from solver.flow import Walls
    from solver.flow.lagrangian import velocity_jump_rows
    from solver.operators import Stencil

    nx, h = 24, 1.6 / 24
    lattice = walled_lattice((nx, nx), 1 / nx, (True, True), wall_layers(2 * 1.6))
    points = lattice.points
    lid = (points[:, 1] > 1.0) & (points[:, 0] > 0.0) & (points[:, 0] < 1.0)
    velocity = np.zeros_like(points)
    velocity[lid, 0] = 1.0
    stencil = Stencil.build(points, np.full(points.shape[0], 1 / nx**2), lattice.box, h, "wendland_c2")
    jump = velocity_jump_rows(stencil, Walls(lattice.fluid, lattice.wall_distance, velocity, lattice.mirror))
    fluid = points[lattice.fluid]
    corner = np.minimum(np.hypot(fluid[:, 0], fluid[:, 1] - 1), np.hypot(fluid[:, 0] - 1, fluid[:, 1] - 1))
    support = 2 * h
    assert jump[corner < support].all()  # every particle within a support of a corner
    assert not jump[corner > 2 * support + 1.5 / nx].any()  # none beyond two supports (and the corner's own cell)
    # walls of one velocity: no jump anywhere
    still = velocity_jump_rows(stencil, Walls(lattice.fluid, lattice.wall_distance, np.zeros_like(points), lattice.mirror))
    assert not still.any()


def test_the_impulsive_start_passes_the_disorder_check_with_its_corner_singularity() -> None:
    """The first step from rest on the lattice: max |div u| h / max |u| is 2.4 at the corner particles, below 0.25 elsewhere."""
    from ekflow.scenes.geometry import wall_layers, walled_lattice
    from ekflow.scenes.lid_driven_cavity import SIDES
    from solver.flow import Walls
    from solver.flow.lagrangian import DISORDER_LIMIT, LagrangianFrame, incompressibility_defect, velocity_jump_rows

    nx = 24
    lattice = walled_lattice((nx, nx), 1 / nx, (True, True), wall_layers(2 * 1.6))
    points = lattice.points
    lid = (points[:, 1] > 1.0) & (points[:, 0] > 0.0) & (points[:, 0] < 1.0)
    velocity = np.zeros_like(points)
    velocity[lid, 0] = 1.0
    walls = Walls(lattice.fluid, lattice.wall_distance, velocity, lattice.mirror)
    frame = LagrangianFrame(lattice.box, np.full(points.shape[0], 1 / nx**2), 1.6 / nx, "wendland_c2", 100.0, walls=walls, planes=SIDES)
    n = int(lattice.fluid.sum())
    new, _ = frame.step("implicit2", frame.start(points, np.zeros((n, 2)), np.zeros(n)), 0.5 / nx)  # raises past DISORDER_LIMIT
    configuration = frame.configuration(new.positions)
    model = configuration.model
    raw = np.abs(model.divergence(new.velocity)) * model.h / np.sqrt((new.velocity**2).sum(axis=1)).max()
    jump = velocity_jump_rows(configuration.stencil, model.walls)
    assert raw.max() > 2.0 and raw[~jump].max() < DISORDER_LIMIT
    assert incompressibility_defect(model, new.velocity, jump) == raw[~jump].max()


def test_lagrangian_snapshots_keep_the_moving_particles_positions() -> None:
    dataset, result = run_scene("lid_driven_cavity", {"nx": 16, "frame": "lagrangian", "t_end": 0.2, "output_every": 0.05})
    assert result.status == "ok", result.reason
    assert dataset["snapshot_x"].dims == ("snapshot", "particle") and len(dataset["snapshot_time"]) >= 4
    np.testing.assert_allclose(dataset["snapshot_x"].values[-1], dataset["x"].values)
    np.testing.assert_allclose(dataset["snapshot_y"].values[-1], dataset["y"].values)
    fluid = dataset["kind"].values == 0
    start, end = dataset["snapshot_x"].values[0][fluid], dataset["snapshot_x"].values[-1][fluid]
    assert np.abs(end - start).max() > 0.1 / 16  # the particles moved; walls did not
    np.testing.assert_array_equal(dataset["snapshot_x"].values[0][~fluid], dataset["x"].values[~fluid])


def test_a_wall_pair_next_to_a_corner_extrapolates_through_the_wall_particles_own_side() -> None:
    """β = 1 + d_j/d_i with d_i the distance to the side the wall particle lies behind, not to the nearest side.

    The fluid particle 0.5 dx from the left wall and 1.5 dx below the lid sees the lid's first
    wall layer, 0.5 dx behind the lid, at β = 1 + 0.5/1.5; through its nearest side (the left
    wall) that pair would read 1 + 0.5/0.5 = 2.
    """
    from ekflow.scenes.geometry import wall_layers, walled_lattice
    from ekflow.scenes.lid_driven_cavity import SIDES
    from solver.flow import Walls
    from solver.flow.lagrangian import LagrangianFrame

    nx = 8
    dx = 1 / nx
    lattice = walled_lattice((nx, nx), dx, (True, True), wall_layers(2 * 1.6))
    points = lattice.points
    velocity = np.zeros_like(points)
    velocity[(points[:, 1] > 1.0) & (points[:, 0] > 0.0) & (points[:, 0] < 1.0), 0] = 1.0
    walls = Walls(lattice.fluid, lattice.wall_distance, velocity, lattice.mirror, beta_max=3.0)
    frame = LagrangianFrame(lattice.box, np.full(points.shape[0], dx**2), 1.6 * dx, "wendland_c2", 100.0, walls=walls, planes=SIDES)
    seen = frame.walls_at(points)

    def at(x: float, y: float) -> int:
        return int(np.flatnonzero(np.hypot(points[:, 0] - x, points[:, 1] - y) < 1e-9 * dx)[0])

    fluid, lid, left, corner = at(0.5 * dx, 1 - 1.5 * dx), at(0.5 * dx, 1 + 0.5 * dx), at(-0.5 * dx, 1 - 1.5 * dx), at(-0.5 * dx, 1 + 1.5 * dx)
    beta = seen.extrapolation_factor(np.array([fluid] * 3), np.array([lid, left, corner]))
    # the corner block's particle (behind both) goes through the side it is nearest to, the left wall
    np.testing.assert_allclose(beta, [1 + 0.5 / 1.5, 2.0, 2.0], rtol=1e-12)
    # one side only (a channel): the nearest surface's distance, as before sides were given
    assert Walls(lattice.fluid, seen.wall_distance, velocity, beta_max=3.0).extrapolation_factor(np.array([fluid]), np.array([lid]))[0] == 2.0
