"""The seed's electrokinetic benchmark: gravity-driven flow past four charged corner blocks.

The unit cell of a vertical channel: no-slip side walls at x = 0 and x = 1, periodic along y
(the direction of gravity, g = -gravity ê_y), and four square solid blocks of side
``block_size`` in the cell's corners, fixed to the side walls. Across the periodic boundary the
blocks at y = 0 and y = 1 join, so the channel narrows to 1 - 2·block_size over a height of
2·block_size once per cell. The blocks carry the potential ζ (the seed: a fixed negative one);
the side walls are insulating (zero normal derivative of ψ). An optional applied field E along
the channel (ê_E = ê_y) acts on the double layers at the blocks.

Modelled: Morris/Holmes no-slip on walls and blocks; ψ from the Poisson–Boltzmann equation;
the applied field's force on the charge density; the double layer's own force folded into the
pressure (so with E = 0 the velocity is exactly that of the uncharged channel: the
well-balanced property). Not modelled: ion transport (Poisson–Nernst–Planck), so the double
layer is always at equilibrium. There is no exact reference: the diagnostics are the flow rate
and how the potential changes it.

Frames. ``eulerian`` (default): fixed lattice particles, ψ solved once (particles and ζ do not
change), ``method`` steady by default. ``lagrangian``: the fluid particles move past the fixed
wall and block particles (:class:`solver.flow.lagrangian.LagrangianFrame`, h 1.6 dx by
default, ``method`` march only); the side walls are :class:`WallPlane` surfaces and each column
of blocks one :class:`solver.flow.surfaces.WallBox`, periodic along y, so the blocks at y = 0
and y = 1 are one solid and, beyond its convex corners, the box's normal is the direction from
the corner. Shifting keeps its wall-normal part and the wall layer holds every fluid particle
at least ``wall_layer`` (½) spacing off every surface, corners included
(:mod:`solver.flow.shifting`). With E ≠ 0, ψ is solved again on every configuration the frame
builds, by Newton from the last ψ on the last hierarchy
(:class:`solver.electrostatics.moving.MovingDoubleLayer`), and once more where the particles
end; with E = 0 the flow does not depend on ψ, which is solved once, at the end. The first
steps keep the particles on the lattice until the start-up's projection defect has fallen below
0.8 of the frame's disorder limit (``lattice_steps``, :func:`settle_on_lattice`): from rest the
incremental pressure builds up by a fixed factor per step whatever the step, and the frame would
read that as disorder on a perfect lattice. The march then goes to ``t_end`` in pieces of about
a viscous time (Re), without a steady stop (``steady_tol`` is not used). Diagnostics of the
frame: ``pb_solves``, ``pb_hierarchy_builds``, ``configurations``, ``lattice_steps``,
``min_wall_distance``, ``wall_layer_moves``, ``largest_wall_layer_move`` and
``flow_rate_last_change``. Measured (κ 10, E 0.1, the change Q(ζ -4) - Q(ζ 0), t_end 0.5):
0.1216, 0.1162, 0.1136 at nx 16, 32, 64 against the Eulerian steady 0.1172, 0.1142, 0.1125
(3.8, 1.8, 1.0 %); see docs/validation.md.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ekflow.scenes.electrokinetics import (
    POTENTIAL_LONG_NAMES,
    CoupledScene,
    Potential,
    coupled_fields,
    coupled_flow_parameters,
    electrokinetic_force,
    electrokinetic_parameters,
    gravity_parameter,
    integrate_coupled,
    method_from_frame,
    potential_diagnostics,
    solve_potential,
)
from ekflow.scenes.flow_results import (
    LAGRANGIAN_WALL_PARAMETERS, OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, flow_result, h_per_dx_from_frame, march_in_pieces,
    run_diagnostics,
)
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult, register_scene
from ekflow.scenes.solids import SolidGeometry, box_distance, carve_solids, half_plane_distance
from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.box import Box
from solver.electrostatics import ChargedSurfaces
from solver.electrostatics.moving import MovingDoubleLayer
from solver.flow import DivergedError, EulerianFrame, FlowModel, FlowState, RunStatistics, Walls, stable_time_step
from solver.flow.lagrangian import DISORDER_LIMIT, LagrangianFrame, LagrangianState, incompressibility_defect
from solver.flow.surfaces import WallBox, WallPlane, WallSurface
from solver.kernels import KERNELS
from solver.operators import Stencil

#: Cap of the wall extrapolation factor: at the blocks' corners a fluid particle can be much
#: closer to the surface than the solid particle it sees (as in cylinder_lattice).
BETA_MAX = 3.0
#: Surface indices of carve_solids: the two side walls, then the blocks.
SIDE_WALLS, BLOCKS = (0, 1), 2
#: Smoothing lengths (in spacings) when ``h_per_dx`` is not given: the compact lattice stencil
#: for fixed particles, about 30 neighbours for moving ones (as cylinder_lattice).
DEFAULT_H_PER_DX = {"eulerian": 1.0, "lagrangian": 1.6}


def buried_block_particles(nx: int, block_size: float, support_per_dx: float) -> int:
    """Lattice particles of :func:`corner_geometry`, side-wall layers included, more than the kernel reach inside a block.

    A particle within ``block_size - reach`` of a block's centre line along both axes is deeper
    than the reach behind that block's faces, so :meth:`SolidGeometry.near_fluid` leaves it
    out; the count is the product of the two axes' counts (a hair inside, so that a particle
    on the edge is never counted out).
    """
    dx = 1.0 / nx
    margin = block_size - support_per_dx * dx - 1e-6 * dx
    if margin <= 0.0:
        return 0
    layers = wall_layers(support_per_dx)
    x = (np.arange(-layers, nx + layers) + 0.5) * dx
    y = (np.arange(nx) + 0.5) * dx
    across = int(np.count_nonzero(np.abs(x) < margin) + np.count_nonzero(np.abs(x - 1.0) < margin))
    along = int(np.count_nonzero(np.abs(y - np.round(y)) < margin))
    return across * along


def corner_geometry(nx: int, block_size: float, support_per_dx: float):
    """Lattice particles of the cell, split into fluid and solid, with the blocks' surface index."""
    dx = 1.0 / nx
    lattice = walled_lattice((nx, nx), dx, (True, False), wall_layers(support_per_dx))
    period = (None, 1.0)
    blocks_left = box_distance((0.0, 0.0), (block_size, block_size), period)
    blocks_right = box_distance((1.0, 0.0), (block_size, block_size), period)
    surfaces = (
        half_plane_distance(0, 0.0, fluid_above=True),
        half_plane_distance(0, 1.0, fluid_above=False),
        lambda points: np.minimum(blocks_left(points), blocks_right(points)),
    )
    geometry = carve_solids(lattice.points, lattice.box, dx, surfaces)
    # solid particles beyond every fluid particle's kernel support take no part: drop them
    return lattice.box, dx, geometry.near_fluid(support_per_dx * dx + 1e-9)


def corner_surfaces(box: Box, block_size: float) -> tuple[WallSurface, ...]:
    """The cell's surfaces for moving particles: the side walls x = 0 and x = 1, and the two columns of blocks.

    Each column is one :class:`WallBox` of half width ``block_size`` centred on a side wall at
    y = 0: periodic along y, it is the block at y = 0 and the one at y = 1 joined across the
    periodic boundary (no face at y = 0), and it reaches a block's width into the side wall's
    layers, where the wall plane already bounds the fluid. Their signed distances are those
    :func:`corner_geometry` carves the lattice with.
    """
    half_width = (block_size, block_size)
    return (
        WallPlane(0, 0.0, 1.0),
        WallPlane(0, 1.0, -1.0),
        WallBox((0.0, 0.0), half_width, box),
        WallBox((1.0, 0.0), half_width, box),
    )


def surface_distance(points: np.ndarray, surfaces: tuple[WallSurface, ...]) -> np.ndarray:
    """Distance of each of ``points`` to the nearest of ``surfaces``, positive in the fluid, (N,)."""
    return np.min([surface.signed_distance(points) for surface in surfaces], axis=0)


class EkCorners(CoupledScene):
    """Gravity-driven channel flow past four charged corner blocks, with an optional applied field."""

    name = "ek_corners"
    description = "vertical channel cell, periodic along gravity, four charged corner blocks (seed benchmark)"
    reference = "none (diagnostics: flow rate and its change by the potential)"
    error_diagnostic = None  # no reference solution: the report lists its runs only
    gravity_per_reynolds = 8.0
    parameters = coupled_flow_parameters(("eulerian", "lagrangian")) + electrokinetic_parameters(zeta=-4.0, kappa=20.0, field=0.0) + (
        gravity_parameter("along -y", gravity_per_reynolds, "an open channel's centreline speed would be 1"),
        Parameter("block_size", float, 0.25, "side of the corner blocks (units L)", minimum=0.05, maximum=0.45),
        Parameter(
            "h_per_dx", float, None, "smoothing length in particle spacings", minimum=0.5, maximum=3.0,
            none_means="1.0 eulerian, 1.6 lagrangian",
        ),
        Parameter("shifting", bool, True, "particle shifting (lagrangian frame only)"),
        *LAGRANGIAN_WALL_PARAMETERS,
        OUTPUT_EVERY,
    )

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, ``h_per_dx`` and ``method`` derived from the frame where not given."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, DEFAULT_H_PER_DX)
        return method_from_frame(parameters, self.name)

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``(nx + 2 layers) × nx``, the cell's lattice and side-wall layers, less the particles buried in the blocks."""
        nx, support_per_dx = parameters["nx"], KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        lattice = (nx + 2 * wall_layers(support_per_dx)) * nx
        return lattice - buried_block_particles(nx, parameters["block_size"], support_per_dx)

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        nx, reynolds = parameters["nx"], parameters["Re"]
        kernel = KERNELS[parameters["kernel"]]
        h_per_dx = parameters["h_per_dx"]
        box, dx, geometry = corner_geometry(nx, parameters["block_size"], kernel.support * h_per_dx)
        points, fluid = geometry.points, geometry.fluid
        volume = np.full(points.shape[0], dx * dx)
        on_blocks = geometry.surface == BLOCKS
        # speed scale: the open channel's centreline speed under gravity, or Helmholtz–Smoluchowski
        speed = max(parameters["gravity"] * reynolds / 8.0, abs(parameters["zeta"] * parameters["E"]), 1e-12)
        dt = parameters["dt"] or stable_time_step(h_per_dx * dx, reynolds, speed, parameters["scheme"])
        if parameters["frame"] == "lagrangian":
            return self._run_lagrangian(parameters, box, dx, geometry, dt, progress)
        stencil = Stencil.build(points, volume, box, h_per_dx * dx, kernel)
        surfaces = ChargedSurfaces(
            electrolyte=fluid,
            surface_distance=geometry.surface_distance,
            zeta=np.where(on_blocks, parameters["zeta"], 0.0),
            charged=on_blocks,
            mirror=geometry.mirror,
        )
        potential = solve_potential(stencil, surfaces, parameters)
        n_fluid = int(fluid.sum())
        force = np.zeros((n_fluid, 2))
        force[:, 1] = -parameters["gravity"]
        if parameters["E"] != 0.0:
            force += electrokinetic_force(potential.charge, parameters["E"], np.array([0.0, 1.0]), reynolds)
        walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
        model = FlowModel(stencil, reynolds, parameters["operators"], lambda t: force, walls)
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        state, statistics = integrate_coupled(model, parameters, potential, dt, progress, recorder)
        return corner_result(parameters, geometry, volume, state, statistics, potential, dt, recorder, {}, {})

    def _run_lagrangian(
        self, parameters: dict, box: Box, dx: float, geometry: SolidGeometry, dt: float, progress: Progress | None
    ) -> SceneResult:
        """Moving fluid particles past the fixed walls and blocks; ψ solved again on every configuration.

        The applied field's force (E/Re) ρ_e ê_y depends on where the particles are:
        :class:`MovingDoubleLayer` is the frame's ``configuration_force`` and solves PB once for
        every configuration the frame builds, from the last ψ. Without a field (E = 0) the
        double layer's force is a pure gradient, left to the pressure, so the flow does not
        depend on ψ and PB is solved once, where the particles end up (as without a charge:
        not at all).
        """
        reynolds, points, fluid = parameters["Re"], geometry.points, geometry.fluid
        kernel, h = KERNELS[parameters["kernel"]], parameters["h_per_dx"] * dx
        volume = np.full(points.shape[0], dx * dx)
        on_blocks = geometry.surface == BLOCKS
        zeta = np.where(on_blocks, parameters["zeta"], 0.0)
        n_fluid = int(fluid.sum())
        gravity = np.zeros((n_fluid, 2))
        gravity[:, 1] = -parameters["gravity"]
        layer = None
        if np.any(zeta != 0.0):
            layer = MovingDoubleLayer(
                parameters["kappa"], zeta, on_blocks, np.array([0.0, parameters["E"] / reynolds]),
                parameters["pb_model"], parameters["nu"], parameters["operators"],
            )
        walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
        surfaces = corner_surfaces(box, parameters["block_size"])
        frame = LagrangianFrame(
            box, volume, h, kernel, reynolds, parameters["operators"], shifting=parameters["shifting"], body_force=lambda t: gravity,
            walls=walls, surfaces=surfaces, configuration_force=layer if parameters["E"] != 0.0 else None,
            wall_shift=parameters["wall_shift"], wall_layer=parameters["wall_layer"],
        )
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        rest = FlowState(np.zeros((n_fluid, 2)), np.zeros(n_fluid))
        try:
            model = frame.model(points)
        except DivergedError as error:  # PB did not converge on the lattice
            return SceneResult(fields={}, diagnostics={"pb_solves": layer.n_solves}, status="failed", reason=error.reason)
        # the first steps keep the particles on the lattice: from rest the incremental pressure
        # builds up by a fixed factor per step whatever the step, and the frame would read the
        # projection defect of that start-up as disorder (see the module docstring)
        rest, lattice_statistics = settle_on_lattice(model, parameters["scheme"], rest, dt, parameters["t_end"])
        if lattice_statistics.status != "ok":
            return flow_result({}, {"pb_solves": 0 if layer is None else layer.n_solves}, lattice_statistics)
        state = frame.start(points, rest.velocity, rest.pressure, time=rest.time, model=model)
        recorder.start(state)
        state, statistics, checks = march_lagrangian(frame, parameters, state, dt, recorder, progress)
        for name in ("n_steps", "helmholtz_iterations", "poisson_iterations"):
            setattr(statistics, name, getattr(statistics, name) + getattr(lattice_statistics, name))
        points = state.positions
        potential = Potential(np.zeros(points.shape[0]), np.zeros(n_fluid), 0, 0, True, 0.0)
        if layer is not None:
            try:
                # ψ where the particles ended up, after their last shift: a configuration the
                # frame never built a model on (with E = 0, the only one solved)
                layer(Stencil.build(points, volume, box, h, kernel), frame.walls_at(points))
            except DivergedError as error:
                if statistics.status == "ok":
                    statistics.status, statistics.reason = "failed", error.reason
            if layer.psi is not None:
                problem = layer.problem
                potential = Potential(
                    problem.boundary_values(layer.psi), problem.charge_density(layer.psi), layer.newton_iterations, layer.linear_iterations,
                    True, 0.0,
                )
        extra: dict[str, float | int] = {
            "pb_solves": 0 if layer is None else layer.n_solves,
            "pb_hierarchy_builds": 0 if layer is None or layer.linear_solver is None else layer.linear_solver.n_builds,
            "configurations": frame.n_models,
            "lattice_steps": lattice_statistics.n_steps,
            "min_wall_distance": float(surface_distance(points[fluid], surfaces).min()),
            "wall_layer_moves": frame.layer_moves,
            "largest_wall_layer_move": frame.largest_layer_move,
        }
        if len(checks) >= 2 and checks[-1][1] != 0.0:
            extra["flow_rate_last_change"] = abs(checks[-1][1] / checks[-2][1] - 1.0)
        long_names = {
            "pb_solves": "Poisson-Boltzmann solves: one per configuration the frame builds (E != 0) and one where the particles end",
            "pb_hierarchy_builds": "AMG hierarchies built for the Poisson-Boltzmann solves",
            "configurations": "particle configurations the frame built a flow model on",
            "lattice_steps": "first steps on the fixed lattice, until the start-up's projection defect fell below 0.8 of the disorder limit",
            "min_wall_distance": "smallest distance of a fluid particle to a wall or block at t_final (units L)",
            "wall_layer_moves": "particle moves by the wall layer (no particle closer than wall_layer spacings to a surface)",
            "largest_wall_layer_move": "longest move by the wall layer, in particle spacings",
            "flow_rate_last_change": "relative change of the flow rate over the march's last piece (about a viscous time, Re)",
        }
        return corner_result(parameters, geometry, volume, state, statistics, potential, dt, recorder, extra, long_names)


#: Most first steps on the fixed lattice before the particles move (:func:`settle_on_lattice`).
MAX_LATTICE_STEPS = 50
#: The particles start to move once the lattice's projection defect is below this share of the
#: disorder limit, a margin for the defect that moving particles add.
LATTICE_DEFECT = 0.8


def settle_on_lattice(model: FlowModel, scheme: str, state: FlowState, dt: float, t_end: float) -> tuple[FlowState, RunStatistics]:
    """Steps of ``scheme`` on the fixed particles of ``model`` until its projection defect is below :data:`LATTICE_DEFECT` of the disorder limit.

    From rest the incremental projection builds the pressure up over several steps: on the
    lattice (nx 32, κ 10, E 0.1) the defect max|∇·u| h / max|u| after steps 1 to 5 is 0.70,
    0.51, 0.38, 0.30, 0.23, the same with a quarter of the step, while the developed flow's is
    0.04; :data:`solver.flow.lagrangian.DISORDER_LIMIT` (0.25) would end the Lagrangian run at
    step 1 on a perfect lattice. At most :data:`MAX_LATTICE_STEPS` steps, and none past ``t_end``.
    """
    frame, statistics = EulerianFrame(model, convection=False), RunStatistics()
    while statistics.n_steps < MAX_LATTICE_STEPS and state.time < t_end * (1.0 - 1e-12):
        try:
            state, info = frame.step(scheme, state, min(dt, t_end - state.time))
        except DivergedError as error:
            statistics.status, statistics.reason, statistics.failed_step = "diverged", error.reason, error.step
            break
        statistics.n_steps += 1
        statistics.helmholtz_iterations += info.helmholtz_iterations
        statistics.poisson_iterations += info.poisson_iterations
        if incompressibility_defect(model, state.velocity) < LATTICE_DEFECT * DISORDER_LIMIT:
            break
    return state, statistics


def march_lagrangian(
    frame: LagrangianFrame, parameters: dict, state: LagrangianState, dt: float, recorder: FlowRecorder, progress: Progress | None
) -> tuple[FlowState, RunStatistics, list[tuple[float, float]]]:
    """March to ``t_end`` about one viscous time (Re) at a time; returns the state, the statistics and (t, flow rate) after each piece.

    No steady stop: a moving particle's velocity keeps changing along its path in a steady flow.
    Each piece is a whole number of steps (at least one), so that no step is cut short.
    """
    fluid_volume, checks = frame.volume[frame.fluid], []

    def check(state: FlowState, start: float) -> bool:
        checks.append((state.time, float((state.velocity[:, 1] * fluid_volume).sum())))
        return False

    state, totals = march_in_pieces(
        frame, parameters["scheme"], state, dt, parameters["t_end"], max(1, round(parameters["Re"] / dt)) * dt, check, recorder.observe, progress
    )
    return state, totals, checks


def corner_result(
    parameters: dict,
    geometry: SolidGeometry,
    volume: np.ndarray,
    state: FlowState,
    statistics: RunStatistics,
    potential: Potential,
    dt: float,
    recorder: FlowRecorder,
    extra: dict[str, float | int],
    extra_long_names: dict[str, str],
) -> SceneResult:
    """The run's fields and diagnostics, either frame; the particles' positions are the state's where they moved."""
    fluid, on_blocks = geometry.fluid, geometry.surface == BLOCKS
    points = getattr(state, "positions", None)
    points = geometry.points if points is None else points
    flow_rate = float((state.velocity[:, 1] * volume[fluid]).sum())  # per unit height: the cell's height is 1
    diagnostics = {
        **run_diagnostics(dt, state, statistics),
        **potential_diagnostics(potential, volume, fluid),
        "n_fluid": int(fluid.sum()),
        "n_solid": int((~fluid).sum()),
        "flow_rate": flow_rate,
        "max_speed": float(np.sqrt((state.velocity**2).sum(axis=1)).max()),
        "helmholtz_smoluchowski_velocity": -parameters["zeta"] * parameters["E"] + 0.0,  # no "-0"
        **extra,
    }
    fields = coupled_fields(points, volume, np.where(fluid, 0, np.where(on_blocks, 2, 1)), state, potential, parameters)
    long_names = {
        **POTENTIAL_LONG_NAMES,
        "flow_rate": "volume flux along y through the channel (negative: downward, with gravity)",
        "max_speed": "largest fluid speed",
        "helmholtz_smoluchowski_velocity": "U_HS = -zeta E",
        **extra_long_names,
    }
    recorded = recorder.result()
    if recorded:
        long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
    return flow_result(fields, diagnostics, statistics, {k: v for k, v in long_names.items() if k in diagnostics or k in fields}, **recorded)


register_scene(EkCorners())
