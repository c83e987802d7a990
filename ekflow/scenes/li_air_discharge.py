"""A Li-air cathode discharging: O₂ reacts at the carbon, Li₂O₂ fills the pores until they clog.

The cathode is a labelled image (``image``, or a generated electrode of overlapping grains
as ``random_electrode``: ``dim``, ``size``, ``porosity``, ``grain_radius``, ``seed``) along
the pore axis x, between the air side (x < 0: the O₂ reservoir, c = 1) and the separator
(x > 1: closed to O₂), periodic along the other axes. Dissolved O₂ starts from the fresh
cathode's steady profile, diffuses (1/``Pe``), is carried by the electrolyte's electro-osmotic flow and reacts at
every carbon surface at the rate ``Da`` c per unit area (deposits: Da × ``passivation``);
each O₂ consumed forms Li₂O₂, which fills the pore voxels next to the surface
(:mod:`ekflow.scenes.discharge`, ``molar_volume_ratio``). Units: L the cathode's thickness, U
the velocity unit, time L/U, c by its saturation value.

Quasi-steady parts (re-solved only when a voxel turns to deposit, reused between):

- the double layer: Poisson–Boltzmann (``ion_model`` boltzmann) or Poisson–Nernst–Planck
  (``pnp``: Li⁺ and the anion from the separator, a reservoir at ψ = 0, with Li⁺ taken up
  where the O₂ reacts at ``ion_sink`` × the O₂ uptake × n₊: 2 per O₂ in the ions' units at the
  bulk concentration, less where Li⁺ is depleted, whose effect on the O₂ kinetics, first
  order in O₂ alone, is not modelled). Both
  relax on the Debye time, far faster than the deposit grows;
- the flow: steady Stokes (:mod:`solver.flow.steady`) under the applied field ``E`` along x
  acting on the double layer's charge; the cell is closed along x (no-slip at the air side and
  the separator), so the electro-osmotic slip drives a recirculation, and without a field or a
  charge the electrolyte is at rest. A uniform body force in a closed cell is balanced by the
  pressure alone, hence none here; the viscous time (Re) is far below the discharge's.

The stencil and the SPH operators' pair weights are built once (particles do not move). A
change of kinds looks again at the particles near the converted voxels only
(:func:`ekflow.scenes.voxels.relabel`), reassembles the boundary terms and matrices, starts
PB's Newton from the last ψ on the last Krylov hierarchy, and hands the transport's step
solvers (their factorisation or hierarchy) to the new matrices: those are kept, applied to the
particles that are still fluid (:meth:`solver.linalg.LinearSolver.keep_unknowns`), until
their convergence rate says to rebuild them; the flow is solved again (``flow_update``).

Series (dimension ``time``, every ``output_every``): ``porosity``, ``deposit_volume``,
``current`` (the O₂ consumption rate per unit cathode volume: the discharge current),
``permeability`` along x of the current pore space (a periodic steady Stokes solve of the
image, k = U/(g Re)), ``flow_rate`` (the superficial velocity that permeability gives under
``body_force``), ``eo_speed`` (rms |u| of the recirculation), ``mean_abs_psi``,
``balance_error`` (of the oxygen balance). Snapshots of c, ψ, |u| and the labels at those times.

The run ends ``ok`` at ``t_end`` or ``clogged`` when the pore space no longer connects the
air side to the separator or the current falls below ``cutoff`` × its first value;
``capacity`` is the O₂ reacted by then per unit cathode volume (units c_s), ``clogging_time``
when it clogged.
"""

from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np

from ekflow.scenes.discharge import DEPOSIT, DepositGrowth, OxygenLedger, transport_boundaries
from ekflow.scenes.electrokinetics import SMOOTHING_LENGTH, electrokinetic_force, pb_parameters, solve_potential
from ekflow.scenes.flow_results import STEADY_DT_PER_RE
from ekflow.scenes.images import ImageError, check_percolation, load_image
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.porous_image import WARMUP_IMAGE, image_path, image_shape, voxel_particles
from ekflow.scenes.random_electrode import electrode_image
from ekflow.scenes.scene import Progress, Scene, SceneResult, register_scene, shared_parameters
from ekflow.scenes.voxels import VoxelGeometry, relabel, voxel_geometry
from solver.electrostatics import ChargedSurfaces, IonState, PoissonNernstPlanck
from solver.flow import FlowModel, FlowState, Walls
from solver.flow.steady import solve_steady
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators
from solver.transport import TRANSPORT_SCHEMES, TransportModel, step as transport_step

#: β cap of the staircase's corners, as the image scenes.
BETA_MAX = 3.0
#: Tolerance of the quasi-steady Stokes solves.
STEADY_RTOL = 1e-6
#: The backward-Euler step (units L²/D of the ions) that relaxes the ions after a change of
#: kinds: far beyond the relaxation across the cathode (order 1), so steady where the
#: separator is reached.
ION_RELAXATION_TIME = 1e3

LONG_NAMES = {
    "porosity": "pore voxels over all voxels of the image",
    "deposit_volume": "volume of Li2O2 formed per unit cathode volume",
    "current": "O2 consumption rate per unit cathode volume (the discharge current, units c_s U / L)",
    "permeability": "permeability along x of the pore space, k = U / (g Re) (units L^2)",
    "flow_rate": "superficial velocity along x under body_force through that pore space",
    "eo_speed": "rms speed of the electro-osmotic recirculation in the closed cell",
    "mean_abs_psi": "volume mean of |psi| over the electrolyte",
    "balance_error": "oxygen balance (dissolved + reacted + trapped - initial - inflow) / largest term at the output times",
    "oxygen_balance_error": "largest |balance_error| over every step of the run",
    "final_porosity": "porosity at the end of the run",
    "capacity": "O2 reacted per unit cathode volume by the end (units c_s)",
    "clogging_time": "time at which the cell clogged (t_end when it did not)",
    "n_conversions": "voxels that turned to deposit",
    "n_rebuilds": "rebuilds of the matrices after a change of kinds",
    "flow_steps": "steps of the steady Stokes solves (fixed-point iterations) over the run",
    "n_flow_solves": "steady Stokes solves of the electro-osmotic flow over the run (flow_update)",
    "min_cation": "lowest Li+ concentration in the electrolyte (ion_model pnp), units of the bulk",
    "c": "dissolved O2 concentration (units of its saturation value)",
    "label": "image label of the particle's voxel: 0 pore, 1 carbon, 2 Li2O2 deposit",
    "snapshot_c": "dissolved O2 at the snapshot times",
    "snapshot_psi": "psi at the snapshot times",
    "snapshot_speed": "|u| at the snapshot times",
    "snapshot_label": "labels at the snapshot times",
}


class LiAirDischarge(Scene):
    """O₂ transport, surface reaction and Li₂O₂ growth in a cathode image until it clogs."""

    name = "li_air_discharge"
    description = "Li-air cathode discharge: O2 transport and reaction, Li2O2 growth and clogging, with the double layer and EOF"
    reference = "none (checks: oxygen balance, clogging time against Da, capacity at low against high Da)"
    error_diagnostic = None
    trend_diagnostics, trend_axis = ("capacity", "clogging_time"), "Da"
    parameters = shared_parameters(
        Re=(0.01, 1e-4, 10.0),
        operators="corrected",
        omit=("nx", "scheme", "frame", "steady_tol"),
        t_end=(400.0, None, 1e5),
        dt=(None, None, 1e3),
    ) + pb_parameters(zeta=-2.0, kappa=20.0) + (
        Parameter("image", str, None, "path of a labelled image (.npy, .tif, .nc); none: a generated electrode", none_means="generated"),
        Parameter("dim", int, 2, "space dimension of the generated electrode", choices=(2, 3)),
        Parameter("size", int, 48, "voxels along each axis of the generated electrode", minimum=8, maximum=256),
        Parameter("porosity", float, 0.7, "target pore fraction of the generated electrode", minimum=0.3, maximum=0.95),
        Parameter("grain_radius", float, 0.08, "grain radius of the generated electrode (units L)", minimum=0.02, maximum=0.3),
        Parameter("seed", int, 0, "seed of the generated electrode", minimum=0),
        Parameter("refine", int, 1, "particles per voxel along each axis", minimum=1, maximum=4),
        SMOOTHING_LENGTH,
        Parameter("Pe", float, 1.0, "Peclet number U L / D of the dissolved O2", minimum=1e-3, maximum=1e4),
        Parameter("Da", float, 1.0, "Damkohler number k / U of the surface reaction on carbon", minimum=0.0, maximum=1e4),
        Parameter("passivation", float, 0.1, "reactivity of Li2O2 surfaces relative to carbon", minimum=0.0, maximum=1.0),
        Parameter("molar_volume_ratio", float, 0.02, "Li2O2 volume per unit of consumed c L^dim (molar volume times c_s)", minimum=1e-6, maximum=10.0),
        Parameter("zeta_deposit", float, None, "potential of Li2O2 surfaces (units kT/e)", minimum=-40.0, maximum=40.0, none_means="zeta"),
        Parameter("E", float, 0.0, "applied field along x (scaled so that U_HS = -zeta E)", minimum=-1e3, maximum=1e3),
        Parameter("body_force", float, 1.0, "body force g of the flow_rate series (units U^2/L)", minimum=0.0, maximum=1e6),
        Parameter("ion_model", str, "boltzmann", "ions in equilibrium (Poisson-Boltzmann) or transported (Poisson-Nernst-Planck)", choices=("boltzmann", "pnp")),
        Parameter("ion_sink", float, 0.2, "ion_model pnp: Li+ consumed per unit O2 consumption, in the ions' units (2 c_s U L / (c_0 D_ion))", minimum=0.0, maximum=1e3),
        Parameter("transport_scheme", str, "backward_euler", "time scheme of the O2 transport", choices=tuple(TRANSPORT_SCHEMES.names())),
        Parameter("output_every", float, 20.0, "time between outputs and snapshots (units L/U)", minimum=0.0, exclusive_minimum=True),
        Parameter("flow_update", float, 0.0, "the flow is solved again once the pore volume converted since its last solve exceeds this fraction of it (0: after every conversion)", minimum=0.0, maximum=1.0),
        Parameter("cutoff", float, 0.05, "clogged once the current falls below this fraction of its first value", minimum=0.0, maximum=1.0),
    )

    def resolve(self, overrides):
        parameters = super().resolve(overrides)
        if parameters["dt"] is None:
            parameters["dt"] = parameters["output_every"] / 20.0
        if parameters["output_every"] > parameters["t_end"]:
            raise ParameterError(f"parameter 'output_every' = {parameters['output_every']:g} exceeds t_end = {parameters['t_end']:g}; allowed: up to t_end")
        if parameters["image"] is not None:
            load_image(image_path(parameters["image"]))  # a bad file fails here, before anything runs
        return parameters

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """The cell's ``refine^dim`` particles per voxel and x padding within the reach, plus its unpadded periodic copy.

        Both are held for the whole run: the cell for ψ, the flow and the O₂, the periodic copy
        for :meth:`Discharge.permeability`. The shape is the generated electrode's, ``size``
        along every axis, or the image's (from its header).
        """
        if parameters["image"] is None:
            shape: tuple[int, ...] = (parameters["size"],) * parameters["dim"]
        else:
            shape = image_shape(image_path(parameters["image"]))
        support_per_dx = KERNELS[parameters["kernel"]].support * parameters["h_per_dx"]
        cell = voxel_particles(shape, parameters["refine"], tuple(a == 0 for a in range(len(shape))), support_per_dx)
        return cell + voxel_particles(shape, parameters["refine"], (False,) * len(shape), support_per_dx)

    def estimated_dimension(self, parameters: Mapping[str, Any]) -> int:
        """``dim`` of the generated electrode, or the image's number of axes."""
        return parameters["dim"] if parameters["image"] is None else len(image_shape(image_path(parameters["image"])))

    def warmup_parameters(self, parameters: Mapping[str, Any]) -> dict[str, Any]:
        """Two steps of the run's ``dt`` on the generated electrode of
        :data:`ekflow.scenes.porous_image.WARMUP_IMAGE` in the run's dimension (the kernels
        follow from the dimension and the physics, not from the image)."""
        warm = {name: value for name, value in parameters.items() if value is not None and name != "image"}
        warm.update(WARMUP_IMAGE, dim=self.estimated_dimension(parameters))
        warm["porosity"] = max(WARMUP_IMAGE["porosity"], float(parameters["porosity"]))
        warm["t_end"] = warm["output_every"] = 2 * float(parameters["dt"])
        return warm

    def run(self, parameters: dict, progress: Progress | None = None) -> SceneResult:
        if parameters["image"] is None:
            labels = electrode_image(parameters["dim"], parameters["size"], parameters["porosity"], parameters["grain_radius"], parameters["seed"])
        else:
            labels = load_image(image_path(parameters["image"]))
        try:
            check_percolation(labels == 0, "x", tuple(a != labels.ndim - 1 for a in range(labels.ndim)))
        except ImageError as error:
            return SceneResult(fields={}, diagnostics={"porosity": float((labels == 0).mean())}, status="failed", reason=str(error).removeprefix("image: "))
        return Discharge(labels, parameters).run(progress)


class Discharge:
    """One discharge run: the cell's particles, the models of its current pore space, and the time loop."""

    def __init__(self, labels: np.ndarray, parameters: dict) -> None:
        self.parameters = p = parameters
        dim = labels.ndim
        self.voxel_size = 1.0 / labels.shape[-1]
        kernel = KERNELS[p["kernel"]]
        spacing = self.voxel_size / p["refine"]
        h = p["h_per_dx"] * spacing
        reach = kernel.support * h + 1e-9 * spacing
        walled = tuple(a == 0 for a in range(dim))  # particle axis x is the pore axis
        self.cell = voxel_geometry(labels, p["refine"], self.voxel_size, walled, reach)
        self.periodic = voxel_geometry(labels, p["refine"], self.voxel_size, (False,) * dim, reach)
        # built once: the particles never move, only their kinds change
        self.stencil = Stencil.build(self.cell.points, self.cell.volume, self.cell.box, h, kernel)
        self.operators = make_operators(self.stencil, p["operators"], self.cell.fluid)
        self.periodic_stencil = Stencil.build(self.periodic.points, self.periodic.volume, self.periodic.box, h, kernel)
        self.periodic_operators = make_operators(self.periodic_stencil, p["operators"], self.periodic.fluid)
        self.growth = DepositGrowth(labels, self.voxel_size, p["molar_volume_ratio"])
        self.image_volume = float(np.prod(np.array(labels.shape) * self.voxel_size))
        self.geometry = self.cell
        self.n_rebuilds = 0
        self._ions: IonState | None = None
        self._flow_state: tuple[np.ndarray, np.ndarray] | None = None
        self._pore_voxels_at_flow = 0  # pore voxels when the flow was last solved
        self._pb_solver = None
        self.n_flow_solves = 0
        self._permeability: tuple[int, float] | None = None
        self.flow_steps = 0

    # --- the quasi-steady models of one pore space ---------------------------------------

    def _surfaces(self, geometry: VoxelGeometry) -> ChargedSurfaces:
        p = self.parameters
        zeta_deposit = p["zeta"] if p["zeta_deposit"] is None else p["zeta_deposit"]
        x = geometry.points[:, 0]
        inside = (x > 0.0) & (x < 1.0)
        zeta = np.where(geometry.label == DEPOSIT, zeta_deposit, p["zeta"])
        zeta = np.where(inside & ~geometry.fluid, zeta, 0.0)  # the air side and the separator are uncharged
        return ChargedSurfaces(geometry.fluid, geometry.surface_distance, zeta, ~geometry.fluid, geometry.mirror)

    def _potential(self, geometry: VoxelGeometry, consumption: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, dict]:
        """(ψ on every particle, charge density on the fluid, diagnostics); ``consumption``: O₂ uptake on every particle (pnp)."""
        p = self.parameters
        surfaces = self._surfaces(geometry)
        if p["ion_model"] == "boltzmann":
            guess, solver = None, None
            if self._pb_solver is not None:
                # Newton from the last ψ, and the Krylov solver's hierarchy kept for the
                # particles that are still electrolyte (a few rows changed)
                guess, solver = self.psi[geometry.fluid], self._pb_solver
                solver.keep_unknowns(_kept(self.geometry.fluid, geometry.fluid))
            potential = solve_potential(self.stencil, surfaces, p, self.operators, guess, solver)
            if not potential.converged:
                raise RuntimeError(f"Poisson-Boltzmann did not converge (residual {potential.residual:.1e})")
            self._pb_solver = potential.linear_solver
            return potential.psi, potential.charge, {}
        separator = ~geometry.fluid & (geometry.points[:, 0] > 1.0)
        fixed = np.stack([separator, separator], axis=1)
        pnp = PoissonNernstPlanck(self.stencil, p["kappa"], surfaces, fixed, np.ones(fixed.shape), operators=self.operators)
        previous = self._ions
        if previous is None:
            # the fresh cathode at zero current: the Boltzmann ions of PB (on the PNP's own
            # Poisson operator), also in closed pores, whose ion content no steady PNP state fixes
            psi, info = pnp.poisson.solve()
            if not info.converged:
                raise RuntimeError(f"Poisson-Boltzmann did not converge (residual {info.residual:.1e})")
            state = IonState(psi, np.exp(-psi), np.exp(psi))
        else:
            if consumption is not None:
                # Li⁺ taken up where O₂ reacts, ion_sink per O₂ at the bulk concentration
                coefficients = np.zeros((pnp.n, 2))
                coefficients[:, 0] = p["ion_sink"] * np.maximum(consumption[geometry.fluid], 0.0)
                pnp.set_uptake(coefficients)
            # one long backward-Euler step from the last state: steady where the separator is
            # reached, each closed pore keeping the ions it had
            start = IonState(previous.psi[geometry.fluid], previous.cation[geometry.fluid], previous.anion[geometry.fluid])
            state, info = pnp.step(start, ION_RELAXATION_TIME)
            if not info.converged:
                raise RuntimeError(f"Poisson-Nernst-Planck did not converge (residual {info.residual:.1e})")
        n_all = geometry.fluid.shape[0]
        self._ions = IonState(*(np.zeros(n_all) for _ in range(3)))
        for mine, values in zip((self._ions.psi, self._ions.cation, self._ions.anion), (state.psi, state.cation, state.anion)):
            mine[geometry.fluid] = values
        psi = pnp.poisson.boundary_values(state.psi)
        return psi, pnp.charge_density(state), {"min_cation": float(state.cation.min())}

    def _flow(self, geometry: VoxelGeometry, charge: np.ndarray) -> np.ndarray:
        """Steady electro-osmotic velocity (n_fluid, dim) in the closed cell; zeros without a field or a charge.

        Started from the last flow on the particles that are still fluid; solved again only
        once the pore volume converted since the last solve exceeds ``flow_update`` of it,
        until then that last flow. A solve after one voxel converts costs about 0.7 of a cold
        one (``python benchmarks/discharge.py --size 64 --E 0.5``), so a positive
        ``flow_update`` trades accuracy for time: 0.01 solved the flow 3x less often and moved
        the capacity by 0.7 % where the flow itself moved it by 1.2 %
        (``tests/ekflow/test_li_air_discharge.py``).
        """
        p = self.parameters
        n_fluid, dim = int(geometry.fluid.sum()), geometry.points.shape[1]
        if p["E"] == 0.0 or not np.any(charge):
            return np.zeros((n_fluid, dim))
        pore_voxels = int(np.count_nonzero(self.growth.labels == 0))
        if self._flow_state is not None and self._pore_voxels_at_flow - pore_voxels <= p["flow_update"] * self._pore_voxels_at_flow:
            return self._flow_state[0][geometry.fluid]
        direction = np.zeros(dim)
        direction[0] = 1.0
        force = electrokinetic_force(charge, p["E"], direction, p["Re"])
        walls = Walls(geometry.fluid, geometry.surface_distance, np.zeros_like(geometry.points), geometry.mirror, beta_max=BETA_MAX)
        model = FlowModel(self.stencil, p["Re"], self.operators, lambda t: force, walls)
        guess = FlowState(np.zeros((n_fluid, dim)), np.zeros(n_fluid))
        if self._flow_state is not None:
            velocity, pressure = self._flow_state
            guess = FlowState(velocity[geometry.fluid], pressure[geometry.fluid])
        state, statistics = solve_steady(model, guess, STEADY_DT_PER_RE * p["Re"], STEADY_RTOL)
        if statistics.status != "ok":
            raise RuntimeError(f"electro-osmotic flow: {statistics.reason}")
        self.flow_steps += statistics.n_steps
        self.n_flow_solves += 1
        self._pore_voxels_at_flow = pore_voxels
        velocity, pressure = np.zeros((geometry.fluid.shape[0], dim)), np.zeros(geometry.fluid.shape[0])
        velocity[geometry.fluid], pressure[geometry.fluid] = state.velocity, state.pressure
        self._flow_state = (velocity, pressure)
        return state.velocity

    def permeability(self) -> float:
        """k along x of the current pore space: the periodic image under a unit body force (solved again only after a change of kinds)."""
        if self._permeability is not None and self._permeability[0] == self.n_rebuilds:
            return self._permeability[1]
        p = self.parameters
        geometry = relabel(self.periodic, self.growth.labels)
        n_fluid, dim = int(geometry.fluid.sum()), geometry.points.shape[1]
        force = np.zeros((n_fluid, dim))
        force[:, 0] = 1.0
        walls = Walls(geometry.fluid, geometry.surface_distance, np.zeros_like(geometry.points), geometry.mirror, beta_max=BETA_MAX)
        model = FlowModel(self.periodic_stencil, p["Re"], self.periodic_operators, lambda t: force, walls)
        state, statistics = solve_steady(model, FlowState(np.zeros_like(force), np.zeros(n_fluid)), STEADY_DT_PER_RE * p["Re"], STEADY_RTOL)
        if statistics.status != "ok":
            return math.nan
        superficial = float((state.velocity[:, 0] * geometry.volume[geometry.fluid]).sum() / self.image_volume)
        self._permeability = (self.n_rebuilds, superficial / p["Re"])
        return self._permeability[1]

    def rebuild(self, consumption: np.ndarray | None = None) -> None:
        """The models of the current labels: ψ, the flow and the O₂ transport (all or nothing: a failed solve keeps the last ones)."""
        p = self.parameters
        geometry = relabel(self.cell, self.growth.labels) if self.n_rebuilds else self.cell
        psi, charge, ion_diagnostics = self._potential(geometry, consumption)
        velocity = self._flow(geometry, charge)
        boundaries = transport_boundaries(geometry, 1.0, p["Da"], p["passivation"])
        # the step solvers (their factorisations or hierarchies) carry over to the new matrices
        self.transport = TransportModel(self.stencil, boundaries, p["Pe"], velocity, previous=self.transport if self.n_rebuilds else None)
        # assigned together once every solve succeeded: a failed rebuild leaves the last
        # consistent state (geometry, ψ, velocity of one pore space) for the run's fields
        self.geometry, self.psi, self.velocity, self.ion_diagnostics = geometry, psi, velocity, ion_diagnostics
        self.n_rebuilds += 1

    # --- the run --------------------------------------------------------------------------

    def run(self, progress: Progress | None) -> SceneResult:
        p = self.parameters
        try:
            self.rebuild()
        except RuntimeError as error:
            return SceneResult(fields={}, diagnostics={}, status="failed", reason=str(error))
        # on every particle: the fresh cathode's steady O₂ profile, so that the current starts
        # from its quasi-steady value rather than from consuming a saturated electrolyte
        concentration = np.zeros(self.geometry.fluid.shape[0])
        concentration[self.geometry.fluid] = self.transport.steady()
        ledger = OxygenLedger(self.transport.mass(concentration[self.geometry.fluid]))
        series: dict[str, list[float]] = {name: [] for name in ("time", "porosity", "deposit_volume", "current", "permeability", "flow_rate", "eo_speed", "mean_abs_psi", "balance_error")}
        snapshots: dict[str, list[np.ndarray]] = {"snapshot_time": [], "snapshot_c": [], "snapshot_psi": [], "snapshot_speed": [], "snapshot_label": []}
        dt, t_end = p["dt"], p["t_end"]
        time, step_index = 0.0, 0
        current = float(self.transport.consumption(concentration[self.geometry.fluid]).sum()) / self.image_volume
        first_current = current
        status, reason, worst_balance, conversions = "ok", "", 0.0, 0
        next_output = 0.0

        def output() -> None:
            fluid = self.geometry.fluid
            series["time"].append(time)
            series["porosity"].append(float((self.growth.labels == 0).mean()))
            series["deposit_volume"].append(self.growth.deposit_volume / self.image_volume)
            series["current"].append(current)
            k = self.permeability()
            series["permeability"].append(k)
            series["flow_rate"].append(k * p["body_force"] * p["Re"])
            volume = self.geometry.volume[fluid]
            speed = np.sqrt((self.velocity**2).sum(axis=1))
            series["eo_speed"].append(float(np.sqrt((speed**2 * volume).sum() / volume.sum())))
            series["mean_abs_psi"].append(float((np.abs(self.psi[fluid]) * volume).sum() / volume.sum()))
            series["balance_error"].append(ledger.error(self.transport.mass(concentration[fluid])))
            all_speed = np.zeros(fluid.shape[0])
            all_speed[fluid] = speed
            snapshots["snapshot_time"].append(time)
            snapshots["snapshot_c"].append(concentration.copy())
            snapshots["snapshot_psi"].append(self.psi.copy())
            snapshots["snapshot_speed"].append(all_speed)
            snapshots["snapshot_label"].append(self.geometry.label.astype(np.int8))

        output()
        next_output += p["output_every"]
        while time < t_end * (1.0 - 1e-12):
            fluid = self.geometry.fluid
            size = min(dt, t_end - time)
            updated, record = transport_step(self.transport, concentration[fluid], size, p["transport_scheme"])
            concentration[fluid] = updated
            ledger.record(record.fluxes)
            self.growth.deposit(self.geometry.points[fluid], record.consumed)
            time += size
            step_index += 1
            current = record.fluxes.consumption / size / self.image_volume
            worst_balance = max(worst_balance, abs(ledger.error(self.transport.mass(concentration[fluid]))))
            full = self.growth.full()
            if full.any():
                conversions += self.growth.convert(full)
                before = self.geometry
                uptake = np.zeros(before.fluid.shape[0])
                uptake[before.fluid] = self.transport.consumption(concentration[before.fluid])
                try:
                    # the Li⁺ sink is the O₂ uptake of this moment, held until the next change of kinds
                    self.rebuild(uptake if p["ion_model"] == "pnp" else None)
                except RuntimeError as error:
                    status, reason = "failed", f"step {step_index}, t {time:.4g}: {error}"
                    break
                # the dissolved O₂ of particles that turned solid is enclosed in the deposit
                turned = before.fluid & ~self.geometry.fluid
                ledger.trap(float((concentration[turned] * before.volume[turned]).sum()))
                concentration[turned] = 0.0
                worst_balance = max(worst_balance, abs(ledger.error(self.transport.mass(concentration[self.geometry.fluid]))))
                try:
                    check_percolation(self.growth.labels == 0, "x", tuple(a != self.growth.labels.ndim - 1 for a in range(self.growth.labels.ndim)))
                except ImageError:
                    status, reason = "clogged", f"the electrolyte no longer connects the air side to the separator at t = {time:.4g}"
            if status == "ok" and current < p["cutoff"] * first_current:
                status, reason = "clogged", f"the current fell below {p['cutoff']:g} of its first value at t = {time:.4g}"
            if status != "ok" or time >= next_output * (1.0 - 1e-12):
                output()
                next_output += p["output_every"]
            if progress is not None:
                progress(min(time / t_end, 1.0))
            if status != "ok":
                break
        return self._result(series, snapshots, concentration, ledger, status, reason, time, step_index, worst_balance, conversions)

    def _result(self, series, snapshots, concentration, ledger, status, reason, time, steps, worst_balance, conversions) -> SceneResult:
        geometry, p = self.geometry, self.parameters
        points, fluid = geometry.points, geometry.fluid
        velocity = np.zeros_like(points)
        velocity[fluid] = self.velocity
        axes = "xyz"[: points.shape[1]]
        fields = {axis: points[:, a] for a, axis in enumerate(axes)}
        fields.update({component: velocity[:, a] for a, component in enumerate("uvw"[: points.shape[1]])})
        fields.update(
            p=np.zeros(points.shape[0]),
            volume=geometry.volume,
            kind=np.where(fluid, 0, 2).astype(np.int8),
            c=concentration,
            psi=self.psi,
            label=geometry.label.astype(np.int8),
        )
        diagnostics = {
            "n_steps": steps,
            "t_final": time,
            "capacity": ledger.reacted / self.image_volume,
            "clogging_time": time if status == "clogged" else p["t_end"],
            "oxygen_balance_error": worst_balance,
            "n_conversions": conversions,
            "n_rebuilds": self.n_rebuilds,
            "flow_steps": self.flow_steps,
            "n_flow_solves": self.n_flow_solves,
            "n_fluid": int(fluid.sum()),
            "final_porosity": float((self.growth.labels == 0).mean()),
            **self.ion_diagnostics,
        }
        snapshot_arrays = {name: np.asarray(values) for name, values in snapshots.items()}
        present = {k: v for k, v in LONG_NAMES.items() if k in fields or k in diagnostics or k in series or k in snapshot_arrays}
        return SceneResult(
            fields=fields,
            diagnostics=diagnostics,
            status=status,
            reason=reason,
            series={name: np.asarray(values, dtype=np.float64) for name, values in series.items()},
            snapshots=snapshot_arrays,
            long_names=present,
        )


def _kept(before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Indices, among the fluid particles of ``before``, of those of ``after`` (a subset: deposits only grow)."""
    number = np.cumsum(before) - 1
    return number[after]


register_scene(LiAirDischarge())
