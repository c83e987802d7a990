"""Flow, double layer and conduction through a voxel image: what `porous_image` and `random_electrode` share.

Units: lengths by L, the image's extent along x (or ``voxel_size`` times the voxel count),
velocities by U, ν = 1/Re. The electrolyte is driven along the flow axis ê by a body force g
and by an applied field E acting on the double layer's charge (f_ek = (1/Re) E ρ_e ê, so that
a thin double layer slips at U_HS = -ζE). Carbon surfaces (label 1 and any label other than
0 and 2) sit at ζ = ``zeta``, deposits (label 2) at ``zeta_deposit``; ψ solves the
Poisson–Boltzmann equation once on fixed particles (not at all when every surface is at
ζ = 0).

Diagnostics (Stokes flow, U superficial: the mean of u·ê over the whole domain, solid
included):

- ``permeability`` k = U_g / (g Re) (units L²) of the body-force-driven flow;
- ``electroosmotic_mobility`` U_eo / E of the field-driven flow, U_eo superficial (units U
  per unit E; -ζ times the porosity for a thin double layer on straight pores);
- ``formation_factor`` σ_bulk/σ_eff of the conduction solve (:mod:`solver.electrostatics.conduction`);
- ``porosity`` (pore voxels over all voxels), ``specific_surface`` (pore-solid face area per
  unit volume, units 1/L), ``n_isolated_pores`` (pore regions that do not cross the image
  along the flow axis), ``flow_rate`` (U of the whole drive).

Disconnected pore regions are kept: each has its own pressure constant (the pressure solve
is singular once per region), so an isolated pore holds its electrolyte at rest under g.

With both drives the run is repeated under the body force alone; Stokes flow is linear, so
the field-driven part is the difference. By default the steady Stokes equations are solved
directly (``method`` steady, :mod:`solver.flow.steady`, to ``steady_rtol``); ``method`` march
runs implicit1 from rest to ``steady_tol`` or ``t_end`` instead.

Frames (as li_air_pore). ``eulerian`` (default): the particles stay on the image's lattice,
ψ solved once, h 1.0 dx. ``lagrangian``: the electrolyte particles move past the fixed solid
particles (:class:`solver.flow.lagrangian.LagrangianFrame`, h 1.6 dx by default, ``method``
march only, dt 0.01 Re by default); the solid is one :class:`solver.flow.surfaces.WallVoxels`
surface, the faces of the solid voxels (padding included), so that beyond a convex corner of
the staircase the normal is the direction from the corner; shifting keeps its wall-normal part
and the wall layer holds every electrolyte particle at least ``wall_layer`` (½) spacing off
the solid, in a concave corner off each of its faces. With E ≠ 0, ψ is solved again on every
configuration (:class:`solver.electrostatics.moving.MovingDoubleLayer`) and once more where
the particles end; with E = 0 once, at the end. The start and the march are li_air_pore's
(:func:`ekflow.scenes.electrokinetics.run_lagrangian`): first steps on the lattice, then
pieces of about a viscous time (Re) to ``t_end``, without a steady stop. The body-force-only
run is a second Lagrangian run from the lattice; the conduction is solved on the lattice.
Particles in isolated pores stay where they are (their pressure region balances g). Frame
diagnostics: ``pb_solves``, ``pb_hierarchy_builds``, ``configurations``, ``lattice_steps``,
``min_wall_distance``, ``wall_layer_moves``, ``largest_wall_layer_move``,
``flow_rate_last_change``. Measured (docs/validation.md): at the same h each frame's
permeability is within 0.3 % of the other's; against the Eulerian default (h 1.0 dx) the
Lagrangian one is 6.9 % above at refine 2 and 2.8 % at refine 4 on the bundled example
(uncharged), the gap of the smoothing length on the staircase.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ekflow.scenes.electrokinetics import (
    LAGRANGIAN_LONG_NAMES,
    POTENTIAL_LONG_NAMES,
    Potential,
    coupled_fields,
    coupled_frame,
    electrokinetic_force,
    integrate_coupled,
    lagrangian_diagnostics,
    moving_double_layer,
    potential_diagnostics,
    run_lagrangian,
    solve_potential,
)
from ekflow.scenes.flow_results import FlowRecorder, flow_result, run_diagnostics
from ekflow.scenes.images import axis_index, check_percolation
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult
from ekflow.scenes.voxels import VoxelGeometry, voxel_geometry, specific_surface
from solver.electrostatics import ChargedSurfaces
from solver.electrostatics.conduction import Conduction, conduct
from solver.electrostatics.moving import MovingDoubleLayer
from solver.flow import FlowModel, FlowState, RunStatistics, Walls
from solver.flow.cleanup import CLEANUP_ITERATIONS
from solver.flow.lagrangian import LagrangianFrame
from solver.flow.shifting import PAIRING_WEIGHT
from solver.flow.surfaces import WallVoxels
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators

#: Label of Li₂O₂ deposits in an image.
DEPOSIT = 2
#: As in cylinder_lattice: β capped where a particle sits close to a corner of the staircase.
BETA_MAX = 3.0
#: Default step in units of Re, and default cap of the run (a run stops once steady).
DT_PER_RE = 0.05
#: Default step of the Lagrangian frame in units of Re. From rest its incremental projection
#: settles by a factor per step rather than per unit time: on the bundled example (h 1.6 dx,
#: uncharged, fixed particles marched) the permeability at t_end 2 is 21 % above the steady
#: one with 0.05 Re and 0.2 % with 0.01 Re.
LAGRANGIAN_DT_PER_RE = 0.01
#: What ``ekflow report`` plots against porosity for the image scenes.
TREND_DIAGNOSTICS = ("permeability", "electroosmotic_mobility", "formation_factor")
#: The Lagrangian frame's treatment of the staircase's first layer (read when a frame is made,
#: so that ``benchmarks/lagrangian_walls.py --images`` can turn each off): the shift's
#: anti-pairing weight R and the divergence clean-up's most CG iterations next to the solid.
#: Without them a charged 3D image ends ``diverged`` (the projection leaves 0.3-0.8 at single
#: first-layer particles) and its first-layer particles pair up (to 0.001 spacings).
IMAGE_PAIRING = PAIRING_WEIGHT
IMAGE_CLEANUP_ITERATIONS = CLEANUP_ITERATIONS


def porous_parameters() -> tuple[Parameter, ...]:
    """What both image scenes add to the shared and electrokinetic parameters."""
    return (
        Parameter("refine", int, 2, "particles per voxel along each axis", minimum=1, maximum=16),
        Parameter("flow_axis", str, "x", "axis of the body force, the applied field and the permeability", choices=("x", "y", "z")),
        Parameter("sides", str, "periodic", "periodic along every axis, or no-slip walls normal to the other axes", choices=("periodic", "walls")),
        Parameter("body_force", float, 1.0, "body force g along flow_axis (units U^2/L)", minimum=0.0, maximum=1e6),
        Parameter("zeta_deposit", float, None, "potential of Li2O2 deposits, label 2 (units kT/e)", minimum=-40.0, maximum=40.0, none_means="zeta"),
    )


LONG_NAMES = {
    **POTENTIAL_LONG_NAMES,
    "porosity": "pore voxels over all voxels of the image",
    "specific_surface": "pore-solid face area per unit volume (units 1/L)",
    "n_isolated_pores": "pore regions that do not cross the image along the flow axis",
    "n_pressure_regions": "disconnected fluid regions of the particles, each with its own pressure constant",
    "flow_rate": "superficial velocity along the flow axis of the whole drive",
    "flow_rate_body_force": "superficial velocity under the body force alone",
    "flow_rate_electroosmotic": "flow_rate - flow_rate_body_force: what the applied field adds",
    "permeability": "k = U_g / (g Re), U_g the body-force flow's superficial velocity (units L^2)",
    "electroosmotic_mobility": "U_eo / E of the field-driven flow",
    "formation_factor": "sigma_bulk / sigma_eff of the conduction solve, insulating solids",
    "effective_conductivity": "sigma_eff / sigma_bulk along the flow axis",
    "conduction_iterations": "Krylov iterations of the conduction solve",
    "label": "image label of the particle's voxel: 0 pore, 1 carbon, 2 Li2O2 deposit",
    **LAGRANGIAN_LONG_NAMES,
    "min_wall_distance": "smallest distance of a fluid particle to a solid voxel at t_final (units L)",
}


def _potential_and_flow(geometry, surfaces: ChargedSurfaces, stencil: Stencil, body: np.ndarray, flow_axis: int, parameters: dict):
    """ψ and the flow model driven by ``body`` plus the field's force, on one set of operators.

    Neither the stencil nor the pair weights outlive this call: in 3D they are most of the
    memory a run would otherwise hold (docs/performance.md, "Memory").
    """
    operators = make_operators(stencil, parameters["operators"], geometry.fluid)
    potential = solve_potential(stencil, surfaces, parameters, operators)
    direction = np.zeros(stencil.dim)
    direction[flow_axis] = 1.0
    total = body + electrokinetic_force(potential.charge, parameters["E"], direction, parameters["Re"])
    walls = Walls(geometry.fluid, geometry.surface_distance, np.zeros_like(geometry.points), geometry.mirror, beta_max=BETA_MAX)
    return potential, FlowModel(stencil, parameters["Re"], operators, lambda t: total, walls)


def run_porous_medium(labels: np.ndarray, voxel_size: float, parameters: dict, progress: Progress | None = None) -> SceneResult:
    """Run the flow, the double layer and the conduction through the labelled image ``labels``."""
    dim = labels.ndim
    image_axis = axis_index(parameters["flow_axis"], dim)
    flow_axis = dim - 1 - image_axis  # particle columns are x, y, z; image axes (z,) y, x
    walls_on = parameters["sides"] == "walls"
    walled = tuple(walls_on and a != flow_axis for a in range(dim))
    walled_image = walled[::-1]
    _, _, n_isolated = check_percolation(labels == 0, parameters["flow_axis"], tuple(not w for w in walled_image))
    kernel = KERNELS[parameters["kernel"]]
    spacing = voxel_size / parameters["refine"]
    h = parameters["h_per_dx"] * spacing
    geometry = voxel_geometry(labels, parameters["refine"], voxel_size, walled, kernel.support * h + 1e-9 * spacing)
    points, fluid, box = geometry.points, geometry.fluid, geometry.box
    volume = geometry.volume
    zeta_deposit = parameters["zeta"] if parameters["zeta_deposit"] is None else parameters["zeta_deposit"]
    surface_zeta = np.where(geometry.label == DEPOSIT, zeta_deposit, parameters["zeta"])
    surfaces = ChargedSurfaces(
        electrolyte=fluid,
        surface_distance=geometry.surface_distance,
        zeta=np.where(fluid, 0.0, surface_zeta),
        charged=~fluid,
        mirror=geometry.mirror,
    )
    n_fluid = int(fluid.sum())
    reynolds = parameters["Re"]
    body = np.zeros((n_fluid, dim))
    body[:, flow_axis] = parameters["body_force"]
    # averages are over the image, not the padding of walled sides
    image_volume = float(np.prod(np.array(labels.shape) * voxel_size))
    medium = _Medium(labels, voxel_size, geometry, flow_axis, image_volume, int(n_isolated), walled_image)
    if parameters["frame"] == "lagrangian":
        return _run_lagrangian(medium, surface_zeta, body, parameters, progress)
    potential, model = _potential_and_flow(geometry, surfaces, Stencil.build(points, volume, box, h, kernel), body, flow_axis, parameters)
    conduction = conduct(model, points[fluid], volume[fluid], box, flow_axis, image_volume)
    dt = parameters["dt"] or DT_PER_RE * reynolds
    state, statistics = integrate_coupled(model, parameters, potential, dt, progress)
    body_only = None
    if statistics.status == "ok" and parameters["E"] != 0.0 and potential.newton_iterations > 0 and parameters["body_force"] > 0:
        model.body_force = lambda t: body
        alone, alone_statistics = integrate_coupled(model, parameters, potential, dt)
        body_only = medium.superficial(alone.velocity) if alone_statistics.status == "ok" else math.nan
    return _medium_result(medium, parameters, state, statistics, potential, conduction, model.n_regions, dt, body_only, {})


@dataclass(frozen=True)
class _Medium:
    """The image, its particles and what its diagnostics are taken over."""

    labels: np.ndarray
    voxel_size: float
    geometry: VoxelGeometry
    flow_axis: int
    image_volume: float
    n_isolated: int
    walled_image: tuple[bool, ...]

    def superficial(self, velocity: np.ndarray) -> float:
        """U: the fluid's ∫ u·ê dV over the image's volume."""
        volume = self.geometry.volume[self.geometry.fluid]
        return float((velocity[:, self.flow_axis] * volume).sum() / self.image_volume)


def _medium_result(
    medium: _Medium,
    parameters: dict,
    state: FlowState,
    statistics: RunStatistics,
    potential: Potential,
    conduction: Conduction,
    n_regions: int,
    dt: float,
    body_only: float | None,
    extra: dict[str, float | int],
) -> SceneResult:
    """The fields and diagnostics of either frame; ``body_only``: U of the body-force-only run (None: none was run)."""
    geometry, labels = medium.geometry, medium.labels
    fluid, volume = geometry.fluid, geometry.volume
    flow_rate = medium.superficial(state.velocity)
    diagnostics = {
        **run_diagnostics(dt, state, statistics),
        **potential_diagnostics(potential, volume, fluid),
        "n_fluid": int(fluid.sum()),
        "n_solid": int((~fluid).sum()),
        "porosity": float(np.count_nonzero(labels == 0) / labels.size),
        "specific_surface": specific_surface(labels, medium.voxel_size, medium.walled_image),
        "n_isolated_pores": medium.n_isolated,
        "n_pressure_regions": int(n_regions),
        "flow_rate": flow_rate,
        "effective_conductivity": conduction.effective_conductivity,
        "formation_factor": conduction.formation_factor,
        "conduction_iterations": conduction.iterations,
        **extra,
    }
    if statistics.status == "ok":
        driven_by_field = parameters["E"] != 0.0 and potential.newton_iterations > 0
        if body_only is None:
            body_only = 0.0 if driven_by_field and not parameters["body_force"] > 0 else flow_rate
        diagnostics["flow_rate_body_force"] = body_only
        diagnostics["flow_rate_electroosmotic"] = flow_rate - body_only
        if parameters["body_force"] > 0:
            diagnostics["permeability"] = body_only / (parameters["body_force"] * parameters["Re"])
        if parameters["E"] != 0.0:
            diagnostics["electroosmotic_mobility"] = (flow_rate - body_only) / parameters["E"]
    kind = np.where(fluid, 0, 2)
    points = getattr(state, "positions", None)
    fields = coupled_fields(geometry.points if points is None else points, volume, kind, state, potential, parameters)
    fields["label"] = geometry.label.astype(np.int8)
    present = {name: text for name, text in LONG_NAMES.items() if name in diagnostics or name in fields}
    return flow_result(fields, diagnostics, statistics, present)


def voxel_surface(geometry: VoxelGeometry, reach: float) -> WallVoxels:
    """The image's solid for moving particles: the faces of its solid voxels, padding included, searched within ``reach``."""
    box = geometry.box
    return WallVoxels(geometry.padded != 0, box.lower, geometry.voxel_size, box.periodic, reach)


def _run_lagrangian(medium: _Medium, surface_zeta: np.ndarray, body: np.ndarray, parameters: dict, progress: Progress | None) -> SceneResult:
    """The electrolyte particles move past the fixed solid particles; ψ solved again on every configuration (E ≠ 0).

    As li_air_pore's Lagrangian frame: the solid is one :class:`WallVoxels` surface
    (:func:`voxel_surface`), searched within the kernel reach plus a spacing; with E ≠ 0 the
    :class:`MovingDoubleLayer` is the frame's configuration force, with E = 0 ψ is solved once,
    where the particles end. With both drives the body-force-only run is a second Lagrangian
    run from the lattice without the configuration force. The conduction is solved on the
    lattice, the image's own particles. The frame keeps the staircase's first layer with
    :data:`IMAGE_PAIRING` and :data:`IMAGE_CLEANUP_ITERATIONS`.
    """
    geometry = medium.geometry
    points, fluid, box, volume = geometry.points, geometry.fluid, geometry.box, geometry.volume
    kernel = KERNELS[parameters["kernel"]]
    spacing = geometry.spacing
    h = parameters["h_per_dx"] * spacing
    direction = np.zeros(points.shape[1])
    direction[medium.flow_axis] = 1.0
    walls = Walls(fluid, geometry.surface_distance, np.zeros_like(points), geometry.mirror, beta_max=BETA_MAX)
    layer = moving_double_layer(parameters, np.where(fluid, 0.0, surface_zeta), ~fluid, direction)
    solid = voxel_surface(geometry, kernel.cutoff(h) + spacing)
    surfaces = (solid,)

    def frame_with(configuration_force: MovingDoubleLayer | None) -> LagrangianFrame:
        return coupled_frame(
            box, volume, h, kernel, parameters, body, walls, surfaces, configuration_force, IMAGE_PAIRING, IMAGE_CLEANUP_ITERATIONS,
        )

    field_on = parameters["E"] != 0.0
    frame = frame_with(layer if field_on else None)
    dt = parameters["dt"] or LAGRANGIAN_DT_PER_RE * parameters["Re"]
    run = run_lagrangian(frame, layer, points, parameters, dt, FlowRecorder(None, fluid, volume), progress, axis=medium.flow_axis)
    if run.failed is not None:
        return run.failed
    extra = lagrangian_diagnostics(frame, layer, run, surfaces)
    body_only = None
    if run.statistics.status == "ok" and field_on and layer is not None and parameters["body_force"] > 0:
        alone = run_lagrangian(frame_with(None), None, points, parameters, dt, FlowRecorder(None, fluid, volume), None, axis=medium.flow_axis)
        ok = alone.failed is None and alone.statistics.status == "ok"
        body_only = medium.superficial(alone.state.velocity) if ok else math.nan
    lattice = FlowModel(Stencil.build(points, volume, box, h, kernel), parameters["Re"], parameters["operators"], None, walls)
    conduction = conduct(lattice, points[fluid], volume[fluid], box, medium.flow_axis, medium.image_volume)
    return _medium_result(medium, parameters, run.state, run.statistics, run.potential, conduction, lattice.n_regions, dt, body_only, extra)
