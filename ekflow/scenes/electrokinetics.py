"""What the electrokinetic scenes share: parameters, the potential, and its force on the flow.

docs/design.md's coupling, in the dimensionless units of the flow:

- ψ solves the Poisson–Boltzmann equation ∇²ψ = κ² f(ψ) = -ρ_e once per particle set and set
  of surface potentials (on fixed particles once per run; on moving ones, ``ek_corners``,
  ``li_air_pore`` and the image scenes with ``frame lagrangian``, once per configuration through
  :class:`solver.electrostatics.moving.MovingDoubleLayer`), and never when every surface
  potential is zero (ψ ≡ 0 then);
- the applied field E along ê_E drives the fluid with f_ek = (1/Re) E ρ_e ê_E
  = -(1/Re) E κ² f(ψ) ê_E, so that Helmholtz–Smoluchowski gives U_HS = -ζE;
- the double layer's own force -ρ_e ∇ψ = ∇Π, Π = (κ²Λ/Re) F(ψ) with F' = f and F(0) = 0, is a
  pure gradient: it is folded into the pressure and never enters the momentum equation, so no
  spurious current can appear. The reported pressure is p = p̃ + Π.
"""

from __future__ import annotations

from dataclasses import dataclass, field as dataclass_field

import numpy as np

from ekflow.scenes.flow_results import (
    FlowRecorder, flow_result, march_in_pieces, particle_fields, run_flow, steady_parameters,
)
from ekflow.scenes.parameters import Parameter, ParameterError
from ekflow.scenes.scene import Progress, Scene, SceneResult, shared_parameters
from solver.box import Box
from solver.flow import DivergedError, EulerianFrame, FlowModel, FlowState, RunStatistics, Walls
from solver.flow.lagrangian import DISORDER_LIMIT, LagrangianFrame, LagrangianState, incompressibility_defect
from solver.flow.surfaces import WallSurface
from solver.electrostatics import PB_MODELS, ChargedSurfaces, PoissonBoltzmann, make_model
from solver.electrostatics.moving import MovingDoubleLayer
from solver.kernels import Kernel
from solver.operators import Operators, Stencil
from solver.linalg import LinearSolver


def pb_parameters(zeta: float = 4.0, kappa: float = 10.0) -> tuple[Parameter, ...]:
    """ζ, κ, the PB model and ν: the parameters every PB scene shares."""
    return (
        Parameter("zeta", float, zeta, "wall potential zeta (units kT/e)", minimum=-40.0, maximum=40.0),
        Parameter("kappa", float, kappa, "inverse Debye length kappa (units 1/L)", minimum=0.0, maximum=100.0, exclusive_minimum=True),
        Parameter("pb_model", str, "nonlinear", "charge model f(psi)", choices=tuple(PB_MODELS.names())),
        Parameter("nu", float, 0.0, "Bikerman packing fraction (pb_model bikerman)", minimum=0.0, maximum=1.0),
    )


def electrokinetic_parameters(zeta: float, kappa: float, field: float) -> tuple[Parameter, ...]:
    """The PB parameters, the applied field ``E`` and the osmotic scale ``Lambda`` of a coupled scene."""
    return pb_parameters(zeta, kappa) + (
        Parameter("E", float, field, "applied field (scaled so that U_HS = -zeta E)", minimum=-1e3, maximum=1e3),
        Parameter("Lambda", float, 1.0, "osmotic pressure scale eps (kT/e)^2 / (mu U L)", minimum=0.0, maximum=1e6),
    )


def coupled_flow_parameters(frames: tuple[str, ...] = ("eulerian",)) -> tuple[Parameter, ...]:
    """The shared parameters of the coupled scenes: Stokes-like flow, on fixed particles unless ``frames`` names ``lagrangian`` too.

    ``method`` defaults to ``steady`` with fixed particles only; a scene with both frames gets
    ``method`` derived from the frame (:data:`DEFAULT_METHOD`, :func:`method_from_frame`), since
    moving particles only march.
    """
    method = steady_parameters("steady") if frames == ("eulerian",) else steady_parameters(None, "steady eulerian, march lagrangian")
    return shared_parameters(
        nx=(32, 16, 512),
        Re=(0.02, 1e-3, 100.0),
        scheme="implicit1",
        frame=("eulerian", frames),
        # steady_tol stays off: past sharp corners the projection's slowest mode keeps the
        # largest velocity change near 2e-3 per unit time (ek_corners, nx = 32) long after the
        # flow rate has settled to 1e-4 (measured); t_end = 0.5 is 25 viscous times at Re = 0.02.
        t_end=(0.5, None, 1e4),
    ) + method


#: ``method`` of a coupled scene with both frames when not given: moving particles march (their
#: material velocity keeps changing along the paths of a steady flow, and the steady solve is
#: built on one fixed configuration).
DEFAULT_METHOD = {"eulerian": "steady", "lagrangian": "march"}


def method_from_frame(parameters: dict, scene: str) -> dict:
    """``parameters`` with ``method`` set from the frame where not given; ParameterError for a steady Lagrangian run."""
    if parameters["method"] is None:
        parameters["method"] = DEFAULT_METHOD[parameters["frame"]]
    if parameters["frame"] == "lagrangian" and parameters["method"] != "march":
        raise ParameterError(f"{scene}: the lagrangian frame marches in time (method march)")
    return parameters


def gravity_parameter(direction: str, per_reynolds: float, meaning: str) -> Parameter:
    """``gravity`` (units U²/L) along ``direction``; its default, ``per_reynolds``/Re, is derived."""
    return Parameter(
        "gravity", float, None, f"gravity {direction} (units U^2/L)", minimum=0.0, maximum=1e6,
        none_means=f"{per_reynolds:g}/Re: {meaning}",
    )


SMOOTHING_LENGTH = Parameter("h_per_dx", float, 1.0, "smoothing length in particle spacings", minimum=0.5, maximum=3.0)


class CoupledScene(Scene):
    """A gravity- and field-driven scene: ``gravity`` defaults to ``gravity_per_reynolds``/Re."""

    gravity_per_reynolds = 1.0

    def resolve(self, overrides):
        parameters = super().resolve(overrides)
        if parameters["gravity"] is None:
            parameters["gravity"] = self.gravity_per_reynolds / parameters["Re"]
        return parameters


@dataclass(frozen=True)
class Potential:
    """ψ on every particle, the charge density on the fluid, and what the solve cost."""

    psi: np.ndarray
    charge: np.ndarray
    newton_iterations: int
    linear_iterations: int
    converged: bool
    residual: float
    linear_solver: LinearSolver | None = None


def solve_potential(
    stencil: Stencil,
    surfaces: ChargedSurfaces,
    parameters: dict,
    operators: Operators | None = None,
    guess: np.ndarray | None = None,
    linear_solver: LinearSolver | None = None,
) -> Potential:
    """Solve PB for the scene's ``kappa``, ``pb_model``, ``nu`` and ``operators``; skipped when uncharged.

    ``operators``: built on ``stencil`` already (shared with the flow model), else built here
    from the family ``parameters["operators"]``. ``guess`` (ψ on the electrolyte particles)
    and ``linear_solver`` (an earlier solve's :attr:`Potential.linear_solver`) continue from an
    earlier solve of a nearby problem.
    """
    n_fluid = int(surfaces.electrolyte.sum())
    boundary_zeta = surfaces.zeta[~surfaces.electrolyte & surfaces.charged]
    if boundary_zeta.size == 0 or not np.any(boundary_zeta != 0.0):
        # no charge anywhere: ψ ≡ 0 solves PB exactly, and nothing is solved
        return Potential(np.zeros(surfaces.electrolyte.shape[0]), np.zeros(n_fluid), 0, 0, True, 0.0)
    solver = PoissonBoltzmann(
        stencil, parameters["kappa"], surfaces, model=parameters["pb_model"], nu=parameters["nu"],
        operators=parameters["operators"] if operators is None else operators, linear_solver=linear_solver,
    )
    psi, info = solver.solve(guess)
    return Potential(
        solver.boundary_values(psi), solver.charge_density(psi), info.iterations, info.linear_iterations, info.converged, info.residual,
        solver.linear_solver,
    )


def integrate_coupled(
    model: FlowModel, parameters: dict, potential: Potential, dt: float, progress: Progress | None = None, recorder: FlowRecorder | None = None
) -> tuple[FlowState, RunStatistics]:
    """Run the flow from rest to ``t_end``; a run whose PB solve failed is ``failed`` and not run.

    ``recorder`` (:class:`~ekflow.scenes.flow_results.FlowRecorder`) keeps the states of a march.
    """
    rest = FlowState(np.zeros((model.n_fluid, model.dim)), np.zeros(model.n_fluid))
    if not potential.converged:
        reason = f"Poisson-Boltzmann Newton did not converge (residual {potential.residual:.1e})"
        return rest, RunStatistics(status="failed", reason=reason)
    if recorder is not None and parameters.get("method", "march") == "march":
        recorder.start(rest)
        return run_flow(model, parameters, rest, dt, progress, observe=recorder.observe)
    return run_flow(model, parameters, rest, dt, progress)


def coupled_fields(
    points: np.ndarray,
    volume: np.ndarray,
    kind: np.ndarray,
    state: FlowState,
    potential: Potential,
    parameters: dict,
) -> dict[str, np.ndarray]:
    """Particle fields with ψ, the charge density and p = p̃ + Π; ``kind`` 0 marks the fluid."""
    fluid = kind == 0
    fields = particle_fields(points, fluid, state, volume)
    fields["kind"] = np.asarray(kind, dtype=np.int8)
    fields["p"][fluid] += osmotic_pressure(potential.psi[fluid], parameters, parameters["Re"])
    charge = np.zeros(points.shape[0])
    charge[fluid] = potential.charge
    fields.update(psi=potential.psi, charge=charge)
    return fields


def electrokinetic_force(charge: np.ndarray, field: float, direction: np.ndarray, reynolds: float) -> np.ndarray:
    """f_ek = (1/Re) E ρ_e ê_E on the fluid particles, (n_fluid, dim)."""
    unit = np.asarray(direction, dtype=np.float64) / np.linalg.norm(direction)
    return (field / reynolds) * charge[:, None] * unit[None, :]


def osmotic_pressure(psi: np.ndarray, parameters: dict, reynolds: float) -> np.ndarray:
    """Π = (κ²Λ/Re) F(ψ) with F(ψ) = ∫₀^ψ f: what the double layer adds to the pressure."""
    return (parameters["kappa"] ** 2 * parameters["Lambda"] / reynolds) * make_model(parameters["pb_model"], parameters["nu"]).energy(psi)


def potential_diagnostics(potential: Potential, volume: np.ndarray, fluid: np.ndarray) -> dict[str, float | int]:
    """Newton and linear iteration counts, mean |ψ| over the fluid, and the total charge."""
    fluid_volume = volume[fluid]
    return {
        "newton_iterations": potential.newton_iterations,
        "newton_linear_iterations": potential.linear_iterations,
        "newton_converged": int(potential.converged),
        "mean_abs_psi": float((np.abs(potential.psi[fluid]) * fluid_volume).sum() / fluid_volume.sum()),
        "total_charge": float((potential.charge * fluid_volume).sum()),
    }


POTENTIAL_LONG_NAMES = {
    "newton_iterations": "Newton iterations of the Poisson-Boltzmann solve (0: uncharged, not solved)",
    "newton_linear_iterations": "Krylov iterations inside the Newton solve",
    "newton_converged": "1 when the Poisson-Boltzmann solve converged",
    "mean_abs_psi": "volume mean of |psi| over the electrolyte",
    "total_charge": "net charge of the electrolyte, integral of rho_e",
}


# --- the Lagrangian frame of the coupled scenes (ek_corners, li_air_pore, the image scenes) ---

#: Most first steps on the fixed lattice before the particles move (:func:`settle_on_lattice`).
MAX_LATTICE_STEPS = 50
#: The particles start to move once the lattice's projection defect is below this share of the
#: disorder limit, a margin for the defect that moving particles add.
LATTICE_DEFECT = 0.8


def surface_distance(points: np.ndarray, surfaces: tuple[WallSurface, ...]) -> np.ndarray:
    """Distance of each of ``points`` to the nearest of ``surfaces``, positive in the fluid, (N,)."""
    return np.min([surface.signed_distance(points) for surface in surfaces], axis=0)


def moving_double_layer(parameters: dict, zeta: np.ndarray, charged: np.ndarray, direction: np.ndarray) -> MovingDoubleLayer | None:
    """The double layer that follows the particles, with the field's force (E/Re) ê_E; None when every ζ is zero."""
    if not np.any(zeta != 0.0):
        return None
    return MovingDoubleLayer(
        parameters["kappa"], zeta, charged, (parameters["E"] / parameters["Re"]) * np.asarray(direction, dtype=np.float64),
        parameters["pb_model"], parameters["nu"], parameters["operators"],
    )


def coupled_frame(
    box: Box,
    volume: np.ndarray,
    h: float,
    kernel: Kernel,
    parameters: dict,
    body_force: np.ndarray,
    walls: Walls,
    surfaces: tuple[WallSurface, ...],
    configuration_force: MovingDoubleLayer | None = None,
    pairing: float = 0.0,
    cleanup_iterations: int = 0,
) -> LagrangianFrame:
    """The Lagrangian frame of a coupled scene: its fluid under the fixed ``body_force`` past ``walls`` bounded by ``surfaces``, with the scene's shifting and wall layer.

    ``pairing`` and ``cleanup_iterations``: the frame's anti-pairing weight and divergence
    clean-up next to surfaces (:class:`solver.flow.lagrangian.LagrangianFrame`; the image
    scenes use them, the others neither).
    """
    return LagrangianFrame(
        box, volume, h, kernel, parameters["Re"], parameters["operators"], shifting=parameters["shifting"], body_force=lambda t: body_force,
        walls=walls, surfaces=surfaces, configuration_force=configuration_force,
        wall_shift=parameters["wall_shift"], wall_layer=parameters["wall_layer"], pairing=pairing, cleanup_iterations=cleanup_iterations,
    )


def settle_on_lattice(model: FlowModel, scheme: str, state: FlowState, dt: float, t_end: float) -> tuple[FlowState, RunStatistics]:
    """Steps of ``scheme`` on the fixed particles of ``model`` until its projection defect is below :data:`LATTICE_DEFECT` of the disorder limit.

    From rest the incremental projection builds the pressure up over several steps: on the
    ek_corners lattice (nx 32, κ 10, E 0.1) the defect max|∇·u| h / max|u| after steps 1 to 5
    is 0.70, 0.51, 0.38, 0.30, 0.23, the same with a quarter of the step, while the developed
    flow's is 0.04; :data:`solver.flow.lagrangian.DISORDER_LIMIT` (0.25) would end the
    Lagrangian run at step 1 on a perfect lattice. At most :data:`MAX_LATTICE_STEPS` steps,
    and none past ``t_end``.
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
    frame: LagrangianFrame,
    parameters: dict,
    state: LagrangianState,
    dt: float,
    recorder: FlowRecorder,
    progress: Progress | None,
    axis: int,
) -> tuple[FlowState, RunStatistics, list[tuple[float, float]]]:
    """March to ``t_end`` about one viscous time (Re) at a time; returns the state, the statistics and (t, flow rate along ``axis``) after each piece.

    No steady stop: a moving particle's velocity keeps changing along its path in a steady flow.
    Each piece is a whole number of steps (at least one), so that no step is cut short. The
    flow rate of a check is the fluid's ∫ u_axis dV.
    """
    fluid_volume, checks = frame.volume[frame.fluid], []

    def check(state: FlowState, start: float) -> bool:
        checks.append((state.time, float((state.velocity[:, axis] * fluid_volume).sum())))
        return False

    state, totals = march_in_pieces(
        frame, parameters["scheme"], state, dt, parameters["t_end"], max(1, round(parameters["Re"] / dt)) * dt, check, recorder.observe, progress
    )
    return state, totals, checks


@dataclass
class LagrangianRun:
    """What :func:`run_lagrangian` returns: the end state and the work; ``failed`` a result to return as it is."""

    state: FlowState | None = None
    statistics: RunStatistics | None = None
    potential: Potential | None = None
    lattice_statistics: RunStatistics | None = None
    checks: list[tuple[float, float]] = dataclass_field(default_factory=list)
    failed: SceneResult | None = None


def run_lagrangian(
    frame: LagrangianFrame,
    layer: MovingDoubleLayer | None,
    points: np.ndarray,
    parameters: dict,
    dt: float,
    recorder: FlowRecorder,
    progress: Progress | None,
    axis: int,
) -> LagrangianRun:
    """From rest on the lattice ``points`` to ``t_end``: :func:`settle_on_lattice`, then :func:`march_lagrangian`; ψ where the particles end.

    ``layer``: the double layer (None: uncharged, ψ ≡ 0). It is solved on every configuration
    where it is the frame's ``configuration_force`` (E ≠ 0), and in any case once more on the
    particles' last positions, a configuration the frame never built a model on.
    """
    n_fluid = int(frame.fluid.sum())
    rest = FlowState(np.zeros((n_fluid, points.shape[1])), np.zeros(n_fluid))
    try:
        model = frame.model(points)
    except DivergedError as error:  # PB did not converge on the lattice
        return LagrangianRun(failed=SceneResult(fields={}, diagnostics={"pb_solves": 0 if layer is None else layer.n_solves}, status="failed", reason=error.reason))
    # the first steps keep the particles on the lattice: from rest the incremental pressure
    # builds up by a fixed factor per step whatever the step, and the frame would read the
    # projection defect of that start-up as disorder
    rest, lattice_statistics = settle_on_lattice(model, parameters["scheme"], rest, dt, parameters["t_end"])
    if lattice_statistics.status != "ok":
        return LagrangianRun(failed=flow_result({}, {"pb_solves": 0 if layer is None else layer.n_solves}, lattice_statistics))
    state = frame.start(points, rest.velocity, rest.pressure, time=rest.time, model=model)
    recorder.start(state)
    state, statistics, checks = march_lagrangian(frame, parameters, state, dt, recorder, progress, axis)
    for name in ("n_steps", "helmholtz_iterations", "poisson_iterations"):
        setattr(statistics, name, getattr(statistics, name) + getattr(lattice_statistics, name))
    points = state.positions
    potential = Potential(np.zeros(points.shape[0]), np.zeros(n_fluid), 0, 0, True, 0.0)
    if layer is not None:
        try:
            # ψ where the particles ended up, after their last shift: a configuration the
            # frame never built a model on (with E = 0, the only one solved)
            layer(Stencil.build(points, frame.volume, frame.box, frame.h, frame.kernel), frame.walls_at(points))
        except DivergedError as error:
            if statistics.status == "ok":
                statistics.status, statistics.reason = "failed", error.reason
        if layer.psi is not None:
            problem = layer.problem
            potential = Potential(
                problem.boundary_values(layer.psi), problem.charge_density(layer.psi), layer.newton_iterations, layer.linear_iterations,
                True, 0.0,
            )
    return LagrangianRun(state, statistics, potential, lattice_statistics, checks)


#: The long names of :func:`lagrangian_diagnostics`.
LAGRANGIAN_LONG_NAMES = {
    "pb_solves": "Poisson-Boltzmann solves: one per configuration the frame builds (E != 0) and one where the particles end",
    "pb_hierarchy_builds": "AMG hierarchies built for the Poisson-Boltzmann solves",
    "configurations": "particle configurations the frame built a flow model on",
    "lattice_steps": "first steps on the fixed lattice, until the start-up's projection defect fell below 0.8 of the disorder limit",
    "min_wall_distance": "smallest distance of a fluid particle to a wall or block at t_final (units L)",
    "wall_layer_moves": "particle moves by the wall layer (no particle closer than wall_layer spacings to a surface)",
    "largest_wall_layer_move": "longest move by the wall layer, in particle spacings",
    "cleanup_steps": "steps whose projection left max |div u| h / max |u| above the divergence clean-up's target",
    "cleanup_iterations": "CG iterations of the divergence clean-up in all",
    "largest_projection_defect": "largest max |div u| h / max |u| a projection left before its clean-up",
    "flow_rate_last_change": "relative change of the flow rate over the march's last piece (about a viscous time, Re)",
}


def lagrangian_diagnostics(
    frame: LagrangianFrame, layer: MovingDoubleLayer | None, run: LagrangianRun, surfaces: tuple[WallSurface, ...]
) -> dict[str, float | int]:
    """The double layer's solves and :func:`frame_diagnostics` (:data:`LAGRANGIAN_LONG_NAMES`) of a :func:`run_lagrangian` that was not ``failed``."""
    return {
        "pb_solves": 0 if layer is None else layer.n_solves,
        "pb_hierarchy_builds": 0 if layer is None or layer.linear_solver is None else layer.linear_solver.n_builds,
        **frame_diagnostics(frame, run, surfaces),
    }


def frame_diagnostics(frame: LagrangianFrame, run: LagrangianRun, surfaces: tuple[WallSurface, ...]) -> dict[str, float | int]:
    """How the moving particles fared next to ``surfaces`` in a :func:`run_lagrangian` that was not ``failed``."""
    points = run.state.positions
    extra: dict[str, float | int] = {
        "configurations": frame.n_models,
        "lattice_steps": run.lattice_statistics.n_steps,
        "min_wall_distance": float(surface_distance(points[frame.fluid], surfaces).min()),
        "wall_layer_moves": frame.layer_moves,
        "largest_wall_layer_move": frame.largest_layer_move,
        "cleanup_steps": frame.cleanup_steps,
        "cleanup_iterations": frame.cleanup_total,
        "largest_projection_defect": frame.largest_projection_defect,
    }
    checks = run.checks
    if len(checks) >= 2 and checks[-1][1] != 0.0:
        extra["flow_rate_last_change"] = abs(checks[-1][1] / checks[-2][1] - 1.0)
    return extra
