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
0.8 of the frame's disorder limit (``lattice_steps``,
:func:`ekflow.scenes.electrokinetics.settle_on_lattice`, shared with li_air_pore): from rest
the incremental pressure builds up by a fixed factor per step whatever the step, and the frame
would read that as disorder on a perfect lattice. The march then goes to ``t_end`` in pieces of about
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
    LAGRANGIAN_LONG_NAMES,
    POTENTIAL_LONG_NAMES,
    CoupledScene,
    Potential,
    coupled_fields,
    coupled_frame,
    coupled_flow_parameters,
    electrokinetic_force,
    electrokinetic_parameters,
    gravity_parameter,
    integrate_coupled,
    lagrangian_diagnostics,
    method_from_frame,
    moving_double_layer,
    potential_diagnostics,
    run_lagrangian,
    solve_potential,
)
from ekflow.scenes.flow_results import (
    LAGRANGIAN_PARAMETERS, OUTPUT_EVERY, SOLID_H_PER_DX, SNAPSHOT_LONG_NAMES, FlowRecorder, flow_result, h_per_dx_from_frame, run_diagnostics,
)
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult, register_scene
from ekflow.scenes.solids import SolidGeometry, box_distance, carve_solids, half_plane_distance
from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.box import Box
from solver.electrostatics import ChargedSurfaces
from solver.flow import FlowModel, FlowState, RunStatistics, Walls, stable_time_step
from solver.flow.surfaces import WallBox, WallPlane, WallSurface
from solver.kernels import KERNELS
from solver.operators import Stencil

#: Cap of the wall extrapolation factor: at the blocks' corners a fluid particle can be much
#: closer to the surface than the solid particle it sees (as in cylinder_lattice).
BETA_MAX = 3.0
#: Surface indices of carve_solids: the two side walls, then the blocks.
SIDE_WALLS, BLOCKS = (0, 1), 2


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
        *LAGRANGIAN_PARAMETERS,
        OUTPUT_EVERY,
    )

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, ``h_per_dx`` and ``method`` derived from the frame where not given."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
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
        points, fluid = geometry.points, geometry.fluid
        kernel, h = KERNELS[parameters["kernel"]], parameters["h_per_dx"] * dx
        volume = np.full(points.shape[0], dx * dx)
        on_blocks = geometry.surface == BLOCKS
        zeta = np.where(on_blocks, parameters["zeta"], 0.0)
        n_fluid = int(fluid.sum())
        gravity = np.zeros((n_fluid, 2))
        gravity[:, 1] = -parameters["gravity"]
        layer = moving_double_layer(parameters, zeta, on_blocks, np.array([0.0, 1.0]))
        walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
        surfaces = corner_surfaces(box, parameters["block_size"])
        frame = coupled_frame(box, volume, h, kernel, parameters, gravity, walls, surfaces, layer if parameters["E"] != 0.0 else None)
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        run = run_lagrangian(frame, layer, points, parameters, dt, recorder, progress, axis=1)
        if run.failed is not None:
            return run.failed
        extra = lagrangian_diagnostics(frame, layer, run, surfaces)
        long_names = {name: LAGRANGIAN_LONG_NAMES[name] for name in extra}
        state, statistics, potential = run.state, run.statistics, run.potential
        return corner_result(parameters, geometry, volume, state, statistics, potential, dt, recorder, extra, long_names)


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
