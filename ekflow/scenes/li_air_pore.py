"""A periodic segment of a Li-air cathode pore: electrolyte between coated carbon grains.

The periodic unit cell [0, 1)² of a staggered array of carbon grains (discs of radius
``grain_radius`` at the cell's centre and corners). Discharge products (Li₂O₂) coat every
grain as a uniform shell; ``deposit_fraction`` is the share of the clean pore area the shells
fill, so the coated grains have radius R with 2π(R² - R_c²) = deposit_fraction (1 - 2πR_c²).
The deposits' surface carries the potential ζ (Dirichlet), and gravity (along -x ... here
along +x, the pore axis: g = gravity ê_x) and an applied field E ê_x drive the electrolyte.

Diagnostics: the flow rate (the superficial velocity U = mean of u over the whole cell, the
volume flux per unit width), its electro-osmotic part (U minus that of the same pore under
gravity alone, a second run), the Darcy permeability k = ν U_g / g of the gravity-only flow
(units L²), the mean |ψ| over the electrolyte and the net charge of the electrolyte (it
balances the deposits' surface charge).

Modelled: Morris/Holmes no-slip on the grains; ψ from the Poisson–Boltzmann equation
(``pb_model``); the applied field's force on the charge density; the double layer's own force
folded into the pressure. Not modelled: the growth of the deposits during the run (the
geometry is fixed for a run, a sweep over ``deposit_fraction`` stands in for discharge), ion
transport (Poisson–Nernst–Planck), oxygen transport and the electrochemistry; the carbon's own
surface charge (it is fully coated, and with deposit_fraction = 0 the coating is a film of zero
thickness at ζ).

Frames (as ek_corners). ``eulerian`` (default): fixed lattice particles, ψ solved once,
``method`` steady by default, h 1.0 dx. ``lagrangian``: the electrolyte particles move past the
fixed grain particles (:class:`solver.flow.lagrangian.LagrangianFrame`, h 1.6 dx by default,
``method`` march only); the coated grains are periodic :class:`solver.flow.surfaces.WallCylinder`
surfaces (:func:`pore_surfaces`, the one at (0, 0) the corners' quarter discs), shifting keeps
its wall-normal part and the wall layer holds every electrolyte particle at least
``wall_layer`` (½) spacing off the grains. With E ≠ 0, ψ is solved again on every
configuration the frame builds (:class:`solver.electrostatics.moving.MovingDoubleLayer`) and
once more where the particles end; with E = 0 once, at the end. The first steps stay on the
lattice until the start-up's projection defect is below 0.8 of the frame's disorder limit
(:func:`ekflow.scenes.electrokinetics.settle_on_lattice`), and the march goes to ``t_end`` in
pieces of about a viscous time (Re), without a steady stop. The gravity-only run of the
electro-osmotic part is a second Lagrangian run from the lattice in the same frame. Frame
diagnostics: ``pb_solves``, ``pb_hierarchy_builds``, ``configurations``, ``lattice_steps``,
``min_wall_distance``, ``wall_layer_moves``, ``largest_wall_layer_move``,
``flow_rate_last_change``. Measured (defaults: ζ -2, κ 20, E 0.2, deposit_fraction 0.2, t_end
0.5): flow rate, permeability and electro-osmotic part 4.6, 3.8, 7.2 % above the Eulerian
steady ones at nx 32 and 0.5, 0.4, 1.0 % at nx 64; see docs/validation.md.
"""

from __future__ import annotations

import math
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
from ekflow.scenes.solids import SolidGeometry, carve_solids, disc_distance
from solver.box import Box
from solver.electrostatics import ChargedSurfaces
from solver.flow import FlowModel, FlowState, RunStatistics, Walls, stable_time_step
from solver.electrostatics.moving import MovingDoubleLayer
from solver.flow.lagrangian import LagrangianFrame
from solver.flow.surfaces import WallCylinder
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.particles import make_particles

#: As in cylinder_lattice: lattice particles can sit very close to a curved surface.
BETA_MAX = 3.0
#: Centres of the grains in the unit cell (the corners are one grain, by periodicity).
GRAIN_CENTRES = ((0.5, 0.5), (0.0, 0.0))


def coated_radius(grain_radius: float, deposit_fraction: float) -> float:
    """R with 2π(R² - R_c²) = deposit_fraction · (1 - 2πR_c²)."""
    pore = 1.0 - 2.0 * math.pi * grain_radius**2
    return math.sqrt(grain_radius**2 + deposit_fraction * pore / (2.0 * math.pi))


class LiAirPore(CoupledScene):
    """Gravity- and field-driven electrolyte flow through a coated-grain pore."""

    name = "li_air_pore"
    description = "Li-air cathode pore: periodic cell of carbon grains coated with Li2O2 deposits at zeta"
    reference = "none (diagnostics: flow rate, permeability, mean |psi|, charge)"
    error_diagnostic = None  # no reference solution: the report lists its runs only
    gravity_per_reynolds = 100.0
    parameters = coupled_flow_parameters(("eulerian", "lagrangian")) + electrokinetic_parameters(zeta=-2.0, kappa=20.0, field=0.2) + (
        gravity_parameter("along the pore axis x", gravity_per_reynolds, "a gravity-driven superficial velocity of order 1"),
        Parameter("deposit_fraction", float, 0.2, "share of the clean pore area filled by Li2O2 deposits", minimum=0.0, maximum=0.4),
        Parameter("grain_radius", float, 0.2, "radius of the carbon grains (units L)", minimum=0.1, maximum=0.25),
        *LAGRANGIAN_PARAMETERS,
        OUTPUT_EVERY,
    )

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """The resolved parameters, ``h_per_dx`` and ``method`` derived from the frame where not given."""
        parameters = super().resolve(overrides)
        h_per_dx_from_frame(parameters, SOLID_H_PER_DX)
        return method_from_frame(parameters, self.name)

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """``nx²``, the periodic lattice, less a lower bound on the particles buried in the two coated grains.

        A particle closer than R - reach to a grain's centre is deeper than the kernel reach and
        left out; every lattice cell that meets the disc of radius R - reach - dx/√2 has its
        centre in there, so at least that disc's area over dx² particles are.
        """
        nx = parameters["nx"]
        dx = 1.0 / nx
        radius = coated_radius(parameters["grain_radius"], parameters["deposit_fraction"])
        reach = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"] * dx
        core = radius - reach - (math.sqrt(0.5) + 1e-6) * dx
        buried = math.floor(math.pi * core**2 / dx**2) if core > 0.0 else 0
        return nx * nx - len(GRAIN_CENTRES) * buried

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        nx, reynolds = parameters["nx"], parameters["Re"]
        kernel = KERNELS[parameters["kernel"]]
        h_per_dx = parameters["h_per_dx"]
        box = Box.periodic_cube(1.0, 2)
        particles = make_particles("cartesian", box, nx)
        dx = particles.spacing
        radius = coated_radius(parameters["grain_radius"], parameters["deposit_fraction"])
        grains = [disc_distance(centre, radius, (1.0, 1.0)) for centre in GRAIN_CENTRES]
        geometry = carve_solids(particles.points, box, dx, [lambda p: np.minimum(grains[0](p), grains[1](p))])
        geometry = geometry.near_fluid(kernel.support * h_per_dx * dx + 1e-9)
        points, fluid = geometry.points, geometry.fluid
        volume = np.full(points.shape[0], dx * dx)
        n_fluid = int(fluid.sum())
        gravity = np.zeros((n_fluid, 2))
        gravity[:, 0] = parameters["gravity"]
        walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
        speed = max(parameters["gravity"] * reynolds * radius**2, abs(parameters["zeta"] * parameters["E"]), 1e-12)
        dt = parameters["dt"] or stable_time_step(h_per_dx * dx, reynolds, speed, parameters["scheme"])
        if parameters["frame"] == "lagrangian":
            return self._run_lagrangian(parameters, box, dx, radius, geometry, walls, gravity, dt, progress)
        stencil = Stencil.build(points, volume, box, h_per_dx * dx, kernel)
        surfaces = ChargedSurfaces(
            electrolyte=fluid,
            surface_distance=geometry.surface_distance,
            zeta=np.where(fluid, 0.0, parameters["zeta"]),
            charged=~fluid,
            mirror=geometry.mirror,
        )
        potential = solve_potential(stencil, surfaces, parameters)
        electric = electrokinetic_force(potential.charge, parameters["E"], np.array([1.0, 0.0]), reynolds)
        total = gravity + electric
        model = FlowModel(stencil, reynolds, parameters["operators"], lambda t: total, walls)
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        state, statistics = integrate_coupled(model, parameters, potential, dt, progress, recorder)
        gravity_only = None
        if statistics.status == "ok" and parameters["E"] != 0.0 and potential.newton_iterations > 0:
            model.body_force = lambda t: gravity
            alone, alone_statistics = integrate_coupled(model, parameters, potential, dt)
            gravity_only = superficial_velocity(alone, volume, fluid, box) if alone_statistics.status == "ok" else math.nan
        return pore_result(parameters, geometry, volume, box, radius, state, statistics, potential, dt, recorder, gravity_only, {}, {})

    def _run_lagrangian(
        self,
        parameters: dict,
        box: Box,
        dx: float,
        radius: float,
        geometry: SolidGeometry,
        walls: Walls,
        gravity: np.ndarray,
        dt: float,
        progress: Progress | None,
    ) -> SceneResult:
        """Moving electrolyte particles past the fixed grain particles; ψ solved again on every configuration.

        As ek_corners' Lagrangian frame: the grains are periodic :class:`WallCylinder` surfaces
        (:func:`pore_surfaces`); with E ≠ 0 :class:`MovingDoubleLayer` is the frame's
        ``configuration_force`` (the field's force (E/Re) ρ_e ê_x on each configuration), with
        E = 0 the flow does not depend on ψ, solved once where the particles end. The
        gravity-only run for the electro-osmotic part is a second Lagrangian run from the
        lattice, the same frame without the configuration force.
        """
        points, fluid = geometry.points, geometry.fluid
        kernel, h = KERNELS[parameters["kernel"]], parameters["h_per_dx"] * dx
        volume = np.full(points.shape[0], dx * dx)
        layer = moving_double_layer(parameters, np.where(fluid, 0.0, parameters["zeta"]), ~fluid, np.array([1.0, 0.0]))
        surfaces = pore_surfaces(box, radius)

        def frame_with(configuration_force: MovingDoubleLayer | None) -> LagrangianFrame:
            return coupled_frame(box, volume, h, kernel, parameters, gravity, walls, surfaces, configuration_force)

        frame = frame_with(layer if parameters["E"] != 0.0 else None)
        recorder = FlowRecorder(parameters["output_every"], fluid, volume)
        run = run_lagrangian(frame, layer, points, parameters, dt, recorder, progress, axis=0)
        if run.failed is not None:
            return run.failed
        extra = lagrangian_diagnostics(frame, layer, run, surfaces)
        long_names = {name: LAGRANGIAN_LONG_NAMES[name] for name in extra}
        long_names["min_wall_distance"] = "smallest distance of a fluid particle to a coated grain at t_final (units L)"
        gravity_only = None
        if run.statistics.status == "ok" and parameters["E"] != 0.0 and layer is not None:
            alone = run_lagrangian(frame_with(None), None, points, parameters, dt, FlowRecorder(None, fluid, volume), None, axis=0)
            ok = alone.failed is None and alone.statistics.status == "ok"
            gravity_only = superficial_velocity(alone.state, volume, fluid, box) if ok else math.nan
        return pore_result(
            parameters, geometry, volume, box, radius, run.state, run.statistics, run.potential, dt, recorder, gravity_only, extra, long_names
        )


def pore_surfaces(box: Box, radius: float) -> tuple[WallCylinder, ...]:
    """The coated grains for moving particles: one periodic :class:`WallCylinder` of radius ``radius`` per centre of :data:`GRAIN_CENTRES`.

    Their signed distances are those the lattice is carved with (:func:`disc_distance`, periodic
    copies included: the grain at (0, 0) is the four corners' quarter discs).
    """
    return tuple(WallCylinder(centre, radius, box) for centre in GRAIN_CENTRES)


def superficial_velocity(state: FlowState, volume: np.ndarray, fluid: np.ndarray, box: Box) -> float:
    """U = the mean of u_x over the whole cell (solid included): the volume flux per unit width."""
    return float((state.velocity[:, 0] * volume[fluid]).sum() / box.volume)


def pore_result(
    parameters: dict,
    geometry: SolidGeometry,
    volume: np.ndarray,
    box: Box,
    radius: float,
    state: FlowState,
    statistics: RunStatistics,
    potential: Potential,
    dt: float,
    recorder: FlowRecorder,
    gravity_only: float | None,
    extra: dict[str, float | int],
    extra_long_names: dict[str, str],
) -> SceneResult:
    """The run's fields and diagnostics, either frame; ``gravity_only``: U of the gravity-only run (None: this run's, E = 0 or uncharged)."""
    fluid = geometry.fluid
    points = getattr(state, "positions", None)
    points = geometry.points if points is None else points
    superficial = superficial_velocity(state, volume, fluid, box)
    diagnostics = {
        **run_diagnostics(dt, state, statistics),
        **potential_diagnostics(potential, volume, fluid),
        "n_fluid": int(fluid.sum()),
        "n_solid": int((~fluid).sum()),
        "coated_radius": radius,
        "porosity": float(volume[fluid].sum() / box.volume),
        "flow_rate": superficial,
        **extra,
    }
    long_names = {
        **POTENTIAL_LONG_NAMES,
        "coated_radius": "radius of the grains with their deposits",
        "porosity": "electrolyte area fraction of the cell",
        "flow_rate": "superficial velocity along x (volume flux per unit width)",
        **extra_long_names,
    }
    if statistics.status == "ok":
        gravity_only = superficial if gravity_only is None else gravity_only
        diagnostics["flow_rate_gravity"] = gravity_only
        diagnostics["flow_rate_electroosmotic"] = superficial - gravity_only
        if parameters["gravity"] > 0:
            diagnostics["permeability"] = gravity_only / (parameters["Re"] * parameters["gravity"])
        long_names.update(
            flow_rate_gravity="superficial velocity of the same pore under gravity alone",
            flow_rate_electroosmotic="flow_rate - flow_rate_gravity: what the applied field adds",
            permeability="Darcy permeability nu U_g / g of the gravity-driven flow (units L^2)",
        )
    fields = coupled_fields(points, volume, np.where(fluid, 0, 2), state, potential, parameters)
    recorded = recorder.result()
    if recorded:
        long_names.update({name: SNAPSHOT_LONG_NAMES[name] for group in recorded.values() for name in group if name in SNAPSHOT_LONG_NAMES})
    return flow_result(fields, diagnostics, statistics, long_names, **recorded)


register_scene(LiAirPore())
