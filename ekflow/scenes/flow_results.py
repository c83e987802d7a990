"""What every flow scene reports: particle fields, run diagnostics and the scene result."""

from __future__ import annotations

from typing import Callable

import numpy as np

from ekflow.scenes.parameters import Parameter
from ekflow.scenes.scene import Progress, SceneResult
from solver.flow import FlowModel, FlowState, RunStatistics, integrate
from solver.flow.lagrangian import WALL_SHIFTS
from solver.flow.steady import solve_steady, steady_residual

AXES = "xyz"
COMPONENTS = "uvw"


def particle_fields(
    points: np.ndarray,
    fluid: np.ndarray,
    state: FlowState,
    volume: np.ndarray,
    boundary_kind: int = 1,
    boundary_velocity: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Positions, velocity, mean-free pressure, volume and kind of every particle.

    Fluid particles carry the state; wall or solid particles (``boundary_kind`` 1 or 2) carry
    their prescribed velocity (zero unless given) and no pressure.
    """
    dim = points.shape[1]
    velocity = np.zeros_like(points) if boundary_velocity is None else np.array(boundary_velocity, dtype=np.float64)
    velocity[fluid] = state.velocity
    pressure = np.zeros(points.shape[0])
    pressure[fluid] = state.pressure - state.pressure.mean()
    fields = {AXES[a]: points[:, a] for a in range(dim)}
    fields.update({COMPONENTS[a]: velocity[:, a] for a in range(dim)})
    fields.update(p=pressure, volume=volume, kind=np.where(fluid, 0, boundary_kind).astype(np.int8))
    return fields


def run_diagnostics(dt: float, state: FlowState, statistics: RunStatistics) -> dict[str, float | int]:
    """Step size, steps, final time, whether it became steady, linear iterations."""
    return {
        "dt": float(dt if statistics.step_size is None else statistics.step_size),
        "n_steps": statistics.n_steps,
        "t_final": float(state.time),
        "reached_steady": int(statistics.steady),
        "helmholtz_iterations": statistics.helmholtz_iterations,
        "poisson_iterations": statistics.poisson_iterations,
        **({} if statistics.steady_residual is None else {"steady_residual": float(statistics.steady_residual)}),
    }


def h_per_dx_from_frame(parameters: dict, defaults: dict[str, float]) -> dict:
    """``parameters`` with ``h_per_dx`` set to the frame's default (``defaults[frame]``) where not given."""
    if parameters["h_per_dx"] is None:
        parameters["h_per_dx"] = defaults[parameters["frame"]]
    return parameters


def march_in_pieces(
    frame,
    scheme: str,
    state: FlowState,
    dt: float,
    t_end: float,
    every: float,
    check: Callable[[FlowState, float], bool],
    observe: Callable[[FlowState], None] | None = None,
    progress: Progress | None = None,
) -> tuple[FlowState, RunStatistics]:
    """March ``frame`` to ``t_end`` in pieces of ``every``, calling ``check(state, start)`` after each.

    For moving particles, whose material velocity keeps changing along the paths of a steady
    flow, so that ``integrate``'s ``steady_tol`` never fires: ``check`` measures what the scene
    needs at the end of each piece and returns True to stop there (``steady`` set). The
    statistics add up over the pieces; a piece that does not end ``ok`` ends the march.
    """
    totals = RunStatistics()
    while state.time < t_end * (1.0 - 1e-12):
        start = state.time
        target = min(t_end, start + every)
        part = None if progress is None else (lambda f, s=start, e=target: progress((s + f * (e - s)) / t_end))
        state, statistics = integrate(None, scheme, state, dt, target, observe=observe, progress=part, frame=frame)
        totals.n_steps += statistics.n_steps
        totals.helmholtz_iterations += statistics.helmholtz_iterations
        totals.poisson_iterations += statistics.poisson_iterations
        totals.max_speed += statistics.max_speed
        if statistics.status != "ok":
            totals.status, totals.reason, totals.failed_step = statistics.status, statistics.reason, statistics.failed_step
            break
        if check(state, start):
            totals.steady = True
            break
    return state, totals


#: The step of the steady solve's fixed-point map, in units of Re (ten viscous times of L):
#: a large step preconditions best; the answer does not depend on it (sc spheres, nx 16:
#: K the same to 2e-9 for 1, 10 and 100 Re).
STEADY_DT_PER_RE = 10.0


def steady_parameters(default: str | None, none_means: str = "") -> tuple[Parameter, ...]:
    """``method`` (march in time, or solve the steady Stokes equations) and its tolerance ``steady_rtol``.

    ``default`` None: the scene derives ``method`` (from its frame), as ``none_means`` says.
    """
    return (
        Parameter(
            "method", str, default,
            "march: from rest in time to t_end (or steady_tol); steady: the steady Stokes equations, solved to steady_rtol",
            choices=("march", "steady"), **({"none_means": none_means} if default is None else {}),
        ),
        Parameter(
            "steady_rtol", float, 1e-6, "method steady: stop once rms(-grad p + nu lap u + f) <= this * rms(f) and rms(div u) h <= this * rms(u)",
            minimum=1e-12, maximum=0.1,
        ),
    )


def run_flow(
    model: FlowModel,
    parameters: dict,
    state: FlowState,
    dt: float,
    progress: Progress | None = None,
    observe: Callable[[FlowState], None] | None = None,
) -> tuple[FlowState, RunStatistics]:
    """March ``state`` to ``t_end`` (``method`` march) or solve for the steady Stokes flow (``method`` steady).

    ``observe`` is called with the state after every time step of a march (a steady solve has
    no time to observe).
    """
    if parameters.get("method", "march") == "steady":
        step = STEADY_DT_PER_RE * parameters["Re"]
        return solve_steady(model, state, step, parameters["steady_rtol"], progress=progress)
    state, statistics = integrate(
        model, parameters["scheme"], state, dt, parameters["t_end"], observe=observe, progress=progress, steady_tol=parameters["steady_tol"]
    )
    if statistics.status == "ok":
        statistics.steady_residual = steady_residual(model, state)
    return state, statistics


#: ``output_every`` of the time-marched scenes: snapshots and series of the flow as it develops.
OUTPUT_EVERY = Parameter(
    "output_every", float, None, "method march: time between snapshots of the velocity and points of the series (units L/U)",
    minimum=0.0, exclusive_minimum=True, none_means="the final state only",
)
#: How moving particles meet a wall surface (:class:`solver.flow.lagrangian.LagrangianFrame`
#: ``wall_shift`` and ``wall_layer``), for the scenes with walls and a Lagrangian frame.
LAGRANGIAN_WALL_PARAMETERS = (
    Parameter(
        "wall_shift", str, "full", "lagrangian frame: full (the shift keeps its wall-normal part) or slide (removed within a support)",
        choices=WALL_SHIFTS,
    ),
    Parameter(
        "wall_layer", float, 0.5, "lagrangian frame: no particle is left closer than this many spacings to a surface (0: none)",
        minimum=0.0, maximum=0.99,
    ),
)
#: Smoothing lengths (in spacings) of a scene with solid surfaces when ``h_per_dx`` is not
#: given: the compact lattice stencil for fixed particles; moving, disordered particles need
#: about 30 neighbours (as taylor_green).
SOLID_H_PER_DX = {"eulerian": 1.0, "lagrangian": 1.6}
#: The parameters of a scene with solid surfaces and both frames: ``h_per_dx`` (from
#: :data:`SOLID_H_PER_DX` where not given), ``shifting``, ``wall_shift`` and ``wall_layer``.
LAGRANGIAN_PARAMETERS = (
    Parameter(
        "h_per_dx", float, None, "smoothing length in particle spacings", minimum=0.5, maximum=3.0,
        none_means=", ".join(f"{h} {frame}" for frame, h in SOLID_H_PER_DX.items()),
    ),
    Parameter("shifting", bool, True, "particle shifting (lagrangian frame only)"),
    *LAGRANGIAN_WALL_PARAMETERS,
)
#: Relaxation of a lattice cut by curved solids before moving particles start (the cylinder and
#: sphere lattices).
SETTLE_ITERATIONS = Parameter(
    "settle_iterations", int, 100, "lagrangian frame: relaxation sweeps of the lattice at rest before the start (0: none)",
    minimum=0, maximum=10000,
)
#: At most this many snapshots: each is a copy of the velocity of every particle.
MAX_SNAPSHOTS = 1000


class FlowRecorder:
    """Snapshots of the velocity (dimension ``snapshot``) and series of its size (dimension ``t``).

    ``observe`` is given to :func:`run_flow` (or :func:`solver.flow.integrate`); a state is
    kept at t = 0 and at the first step at or past each multiple of ``every``, and the last
    state always. Series: ``mean_speed`` (volume-weighted over the fluid) and
    ``kinetic_energy``; snapshots: ``snapshot_u``, ``snapshot_v`` (``snapshot_w``) and
    ``snapshot_speed`` of every particle (walls and solids at rest, or at
    ``boundary_velocity``). A state with particle ``positions`` (the Lagrangian frame's
    :class:`~solver.flow.lagrangian.LagrangianState`) also gives the positions of every
    particle at each snapshot, ``snapshot_x``, ``snapshot_y`` (``snapshot_z``), which the run
    file keeps as the snapshots' coordinates.

    Parameters
    ----------
    every
        Time between records (``output_every``); ``None``: nothing is recorded.
    fluid, volume
        The fluid mask over all particles, and the particles' volumes.
    boundary_velocity
        (n, dim) the prescribed velocity of the wall and solid particles (a moving lid), or None.
    """

    def __init__(self, every: float | None, fluid: np.ndarray, volume: np.ndarray, boundary_velocity: np.ndarray | None = None) -> None:
        self.every, self.fluid, self.volume = every, np.asarray(fluid, dtype=bool), np.asarray(volume, dtype=float)
        self.boundary_velocity = None if boundary_velocity is None else np.asarray(boundary_velocity, dtype=float)
        self.times: list[float] = []
        self.velocities: list[np.ndarray] = []
        self.positions: list[np.ndarray] = []
        self._last: FlowState | None = None

    @property
    def observe(self) -> Callable[[FlowState], None] | None:
        """The callback for :func:`run_flow`, or ``None`` when nothing is recorded."""
        return self._observe if self.every is not None else None

    def start(self, state: FlowState) -> None:
        """Record the initial state (t = 0)."""
        if self.every is not None:
            self._keep(state)

    def _observe(self, state: FlowState) -> None:
        self._last = state
        if state.time >= len(self.times) * self.every * (1.0 - 1e-9) and len(self.times) < MAX_SNAPSHOTS:
            self._keep(state)

    def _keep(self, state: FlowState) -> None:
        self.times.append(float(state.time))
        self.velocities.append(np.array(state.velocity, dtype=float))
        positions = getattr(state, "positions", None)
        if positions is not None:
            self.positions.append(np.array(positions, dtype=float))

    def _finish(self) -> bool:
        """Keep the last state if it is not yet kept; whether there is anything to return."""
        if self.every is None or not self.times:
            return False
        if self._last is not None and self._last.time > self.times[-1]:
            self._keep(self._last)
        return True

    def series(self) -> dict[str, np.ndarray]:
        """``time``, ``mean_speed`` and ``kinetic_energy`` at the snapshot times (empty without records)."""
        if not self._finish():
            return {}
        weights = self.volume[self.fluid] / self.volume[self.fluid].sum()
        speeds = [np.sqrt((velocity**2).sum(axis=1)) for velocity in self.velocities]
        return {
            "time": np.array(self.times),
            "mean_speed": np.array([float(weights @ speed) for speed in speeds]),
            "kinetic_energy": np.array([0.5 * float(self.volume[self.fluid] @ speed**2) for speed in speeds]),
        }

    def snapshots(self) -> dict[str, np.ndarray]:
        """``snapshot_time``, the velocity and speed of every particle and, where they moved, its positions (empty without records)."""
        if not self._finish():
            return {}
        snapshots: dict[str, np.ndarray] = {"snapshot_time": np.array(self.times)}
        dimension = self.velocities[0].shape[1]
        boundary = np.zeros((self.fluid.size, dimension)) if self.boundary_velocity is None else self.boundary_velocity
        for axis, name in enumerate(COMPONENTS[:dimension]):
            values = np.tile(boundary[:, axis], (len(self.times), 1))
            values[:, self.fluid] = [velocity[:, axis] for velocity in self.velocities]
            snapshots[f"snapshot_{name}"] = values
        speed_values = np.tile(np.sqrt((boundary**2).sum(axis=1)), (len(self.times), 1))
        speed_values[:, self.fluid] = [np.sqrt((velocity**2).sum(axis=1)) for velocity in self.velocities]
        snapshots["snapshot_speed"] = speed_values
        if len(self.positions) == len(self.times):
            stacked = np.stack(self.positions)
            snapshots.update({f"snapshot_{name}": stacked[:, :, axis] for axis, name in enumerate(AXES[:dimension])})
        return snapshots

    def result(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"series": ..., "snapshots": ...}`` for :class:`SceneResult` (empty without records)."""
        if not self._finish():
            return {}
        return {"series": self.series(), "snapshots": self.snapshots()}


SNAPSHOT_LONG_NAMES = {
    "mean_speed": "volume-weighted mean fluid speed at each output time",
    "kinetic_energy": "kinetic energy of the fluid, sum of V |u|^2 / 2, at each output time",
    "snapshot_u": "velocity along x at each snapshot (units of U)",
    "snapshot_v": "velocity along y at each snapshot (units of U)",
    "snapshot_w": "velocity along z at each snapshot (units of U)",
    "snapshot_speed": "speed |u| at each snapshot (units of U)",
}


RUN_LONG_NAMES = {
    "reached_steady": "1 when the steady criterion was met before t_end",
    "steady_residual": "larger of rms(-grad p + nu lap u + f - (u.grad)u) / rms(f) and rms(div u) h / rms(u) of the final state (method steady: Stokes, no convection)",
}


def flow_result(
    fields: dict[str, np.ndarray],
    diagnostics: dict[str, float | int],
    statistics: RunStatistics,
    long_names: dict[str, str] | None = None,
    **extra,
) -> SceneResult:
    """The scene result of a flow run, carrying its status, reason and failed step."""
    return SceneResult(
        fields=fields,
        diagnostics=diagnostics,
        status=statistics.status,
        reason=statistics.reason,
        failed_step=statistics.failed_step,
        long_names={**{k: v for k, v in RUN_LONG_NAMES.items() if k in diagnostics}, **(long_names or {})},
        **extra,
    )
