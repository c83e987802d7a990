"""The seed's electrokinetic benchmark: gravity-driven flow past four charged corner blocks.

The unit cell of a vertical channel: no-slip side walls at x = 0 and x = 1, periodic along y
(the direction of gravity, g = -gravity ê_y), and four square solid blocks of side
``block_size`` in the cell's corners, fixed to the side walls. Across the periodic boundary the
blocks at y = 0 and y = 1 join, so the channel narrows to 1 - 2·block_size over a height of
2·block_size once per cell. The blocks carry the potential ζ (the seed: a fixed negative one);
the side walls are insulating (zero normal derivative of ψ). An optional applied field E along
the channel (ê_E = ê_y) acts on the double layers at the blocks.

Modelled: fixed (Eulerian) lattice particles; Morris/Holmes no-slip on walls and blocks; ψ from
the Poisson–Boltzmann equation, solved once (particles and ζ do not change); the applied
field's force on the charge density; the double layer's own force folded into the pressure
(so with E = 0 the velocity is exactly that of the uncharged channel: the well-balanced
property). Not modelled: ion transport (Poisson–Nernst–Planck), so the double layer is always
at equilibrium; the Lagrangian frame. There is no exact reference: the diagnostics are the
flow rate and how the potential changes it.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from ekflow.scenes.electrokinetics import (
    POTENTIAL_LONG_NAMES,
    SMOOTHING_LENGTH,
    CoupledScene,
    coupled_fields,
    coupled_flow_parameters,
    electrokinetic_force,
    electrokinetic_parameters,
    gravity_parameter,
    integrate_coupled,
    potential_diagnostics,
    solve_potential,
)
from ekflow.scenes.flow_results import OUTPUT_EVERY, SNAPSHOT_LONG_NAMES, FlowRecorder, flow_result, run_diagnostics
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult, register_scene
from ekflow.scenes.solids import box_distance, carve_solids, half_plane_distance
from ekflow.scenes.geometry import wall_layers, walled_lattice
from solver.electrostatics import ChargedSurfaces
from solver.flow import FlowModel, Walls, stable_time_step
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


class EkCorners(CoupledScene):
    """Gravity-driven channel flow past four charged corner blocks, with an optional applied field."""

    name = "ek_corners"
    description = "vertical channel cell, periodic along gravity, four charged corner blocks (seed benchmark)"
    reference = "none (diagnostics: flow rate and its change by the potential)"
    error_diagnostic = None  # no reference solution: the report lists its runs only
    gravity_per_reynolds = 8.0
    parameters = coupled_flow_parameters() + electrokinetic_parameters(zeta=-4.0, kappa=20.0, field=0.0) + (
        gravity_parameter("along -y", gravity_per_reynolds, "an open channel's centreline speed would be 1"),
        Parameter("block_size", float, 0.25, "side of the corner blocks (units L)", minimum=0.05, maximum=0.45),
        SMOOTHING_LENGTH,
        OUTPUT_EVERY,
    )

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
        stencil = Stencil.build(points, volume, box, h_per_dx * dx, kernel)
        on_blocks = geometry.surface == BLOCKS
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
        # speed scale: the open channel's centreline speed under gravity, or Helmholtz–Smoluchowski
        speed = max(parameters["gravity"] * reynolds / 8.0, abs(parameters["zeta"] * parameters["E"]), 1e-12)
        dt = parameters["dt"] or stable_time_step(h_per_dx * dx, reynolds, speed, parameters["scheme"])
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        state, statistics = integrate_coupled(model, parameters, potential, dt, progress, recorder)
        flow_rate = float((state.velocity[:, 1] * volume[fluid]).sum())  # per unit height: the cell's height is 1
        diagnostics = {
            **run_diagnostics(dt, state, statistics),
            **potential_diagnostics(potential, volume, fluid),
            "n_fluid": n_fluid,
            "n_solid": int((~fluid).sum()),
            "flow_rate": flow_rate,
            "max_speed": float(np.sqrt((state.velocity**2).sum(axis=1)).max()),
            "helmholtz_smoluchowski_velocity": -parameters["zeta"] * parameters["E"] + 0.0,  # no "-0"
        }
        fields = coupled_fields(points, volume, np.where(fluid, 0, np.where(on_blocks, 2, 1)), state, potential, parameters)
        long_names = {
            **POTENTIAL_LONG_NAMES,
            "flow_rate": "volume flux along y through the channel (negative: downward, with gravity)",
            "max_speed": "largest fluid speed",
            "helmholtz_smoluchowski_velocity": "U_HS = -zeta E",
        }
        recorded = recorder.result()
        if recorded:
            long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
        return flow_result(fields, diagnostics, statistics, long_names, **recorded)


register_scene(EkCorners())
