"""Flow, double layer and conduction through a voxel image: what `porous_image` and `random_electrode` share.

Units: lengths by L, the image's extent along x (or ``voxel_size`` times the voxel count),
velocities by U, ν = 1/Re. The electrolyte is driven along the flow axis ê by a body force g
and by an applied field E acting on the double layer's charge (f_ek = (1/Re) E ρ_e ê, so that
a thin double layer slips at U_HS = -ζE). Carbon surfaces (label 1 and any label other than
0 and 2) sit at ζ = ``zeta``, deposits (label 2) at ``zeta_deposit``; ψ solves the
Poisson–Boltzmann equation once (not at all when every surface is at ζ = 0).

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
"""

from __future__ import annotations

import math

import numpy as np

from ekflow.scenes.electrokinetics import (
    POTENTIAL_LONG_NAMES,
    coupled_fields,
    electrokinetic_force,
    integrate_coupled,
    potential_diagnostics,
    solve_potential,
)
from ekflow.scenes.flow_results import flow_result, run_diagnostics
from ekflow.scenes.images import axis_index, check_percolation
from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult
from ekflow.scenes.voxels import voxel_geometry, specific_surface
from solver.electrostatics import ChargedSurfaces
from solver.electrostatics.conduction import conduct
from solver.flow import FlowModel, Walls
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators

#: Label of Li₂O₂ deposits in an image.
DEPOSIT = 2
#: As in cylinder_lattice: β capped where a particle sits close to a corner of the staircase.
BETA_MAX = 3.0
#: Default step in units of Re, and default cap of the run (a run stops once steady).
DT_PER_RE = 0.05
#: What ``ekflow report`` plots against porosity for the image scenes.
TREND_DIAGNOSTICS = ("permeability", "electroosmotic_mobility", "formation_factor")


def porous_parameters() -> tuple[Parameter, ...]:
    """What both image scenes add to the shared and electrokinetic parameters."""
    return (
        Parameter("refine", int, 2, "particles per voxel along each axis", minimum=1, maximum=16),
        Parameter("flow_axis", str, "x", "axis of the body force, the applied field and the permeability", choices=("x", "y", "z")),
        Parameter("sides", str, "periodic", "periodic along every axis, or no-slip walls normal to the other axes", choices=("periodic", "walls")),
        Parameter("body_force", float, 1.0, "body force g along flow_axis (units U^2/L)", minimum=0.0, maximum=1e6),
        Parameter("zeta_deposit", float, None, "potential of Li2O2 deposits, label 2 (units kT/e)", minimum=-40.0, maximum=40.0, none_means="zeta"),
        Parameter("h_per_dx", float, 1.0, "smoothing length in particle spacings", minimum=0.5, maximum=3.0),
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
}


def _potential_and_flow(geometry, surfaces: ChargedSurfaces, stencil: Stencil, body: np.ndarray, flow_axis: int, parameters: dict):
    """ψ and the flow model driven by ``body`` plus the field's force, on one set of operators.

    Neither the stencil nor the pair weights outlive this call: in 3D they are most of the
    memory a run would otherwise hold (docs/performance.md, "Memory").
    """
    operators = make_operators(stencil, parameters["operators"])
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
    potential, model = _potential_and_flow(geometry, surfaces, Stencil.build(points, volume, box, h, kernel), body, flow_axis, parameters)
    # averages are over the image, not the padding of walled sides
    image_volume = float(np.prod(np.array(labels.shape) * voxel_size))
    conduction = conduct(model, points[fluid], volume[fluid], box, flow_axis, image_volume)
    dt = parameters["dt"] or DT_PER_RE * reynolds
    state, statistics = integrate_coupled(model, parameters, potential, dt, progress)

    def superficial(velocity: np.ndarray) -> float:
        return float((velocity[:, flow_axis] * volume[fluid]).sum() / image_volume)

    flow_rate = superficial(state.velocity)
    diagnostics = {
        **run_diagnostics(dt, state, statistics),
        **potential_diagnostics(potential, volume, fluid),
        "n_fluid": n_fluid,
        "n_solid": int((~fluid).sum()),
        "porosity": float(np.count_nonzero(labels == 0) / labels.size),
        "specific_surface": specific_surface(labels, voxel_size, walled_image),
        "n_isolated_pores": int(n_isolated),
        "n_pressure_regions": int(model.n_regions),
        "flow_rate": flow_rate,
        "effective_conductivity": conduction.effective_conductivity,
        "formation_factor": conduction.formation_factor,
        "conduction_iterations": conduction.iterations,
    }
    if statistics.status == "ok":
        driven_by_field = parameters["E"] != 0.0 and potential.newton_iterations > 0
        body_only = flow_rate
        if driven_by_field and parameters["body_force"] > 0:
            model.body_force = lambda t: body
            alone, alone_statistics = integrate_coupled(model, parameters, potential, dt)
            body_only = superficial(alone.velocity) if alone_statistics.status == "ok" else math.nan
        elif driven_by_field:
            body_only = 0.0
        diagnostics["flow_rate_body_force"] = body_only
        diagnostics["flow_rate_electroosmotic"] = flow_rate - body_only
        if parameters["body_force"] > 0:
            diagnostics["permeability"] = body_only / (parameters["body_force"] * reynolds)
        if parameters["E"] != 0.0:
            diagnostics["electroosmotic_mobility"] = (flow_rate - body_only) / parameters["E"]
    kind = np.where(fluid, 0, 2)
    fields = coupled_fields(points, volume, kind, state, potential, parameters)
    fields["label"] = geometry.label.astype(np.int8)
    present = {name: text for name, text in LONG_NAMES.items() if name in diagnostics or name in fields}
    return flow_result(fields, diagnostics, statistics, present)
