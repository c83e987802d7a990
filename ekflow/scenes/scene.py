"""Scenes: named, registered problems, and running one into a dataset.

A scene module defines a :class:`Scene` subclass, and registers an instance on import::

    class TaylorGreen(Scene):
        name = "taylor_green"
        description = "periodic decaying vortex"
        reference = "exact solution"
        parameters = shared_parameters(nx=50, Re=(100.0, 0.01, 1e4)) + (
            Parameter("dim", int, 2, "space dimension (3: extruded)", choices=(2, 3)),
        )

        def run(self, parameters, progress=None):
            ...
            return SceneResult(fields={...}, diagnostics={...})

    register_scene(TaylorGreen())        # or SCENES.add(scene.name, scene)
"""

from __future__ import annotations

import abc
import dataclasses
import functools
import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

import numpy as np
from threadpoolctl import ThreadpoolController

from ekflow.scenes.parameters import Parameter, ParameterError
from solver.kernels import DEFAULT_KERNEL, KERNELS
from solver.operators import OPERATOR_FAMILIES
from solver.flow import TIME_SCHEMES as _TIME_SCHEME_REGISTRY
from solver.registry import Registry, did_you_mean

if TYPE_CHECKING:
    import xarray as xr

STATUSES = ("ok", "failed", "diverged", "clogged")
#: Statuses that end a run as its physics does: the run is a result (a clogged discharge
#: is as much one as a run that reached t_end), counted by the CLI's exit code and the report.
RESULT_STATUSES = ("ok", "clogged")
TIME_SCHEMES = tuple(_TIME_SCHEME_REGISTRY.names())
FRAMES = ("lagrangian", "eulerian")

Progress = Callable[[float], None]
#: The resolution and time step of the tiny run a campaign warms its workers with
#: (:meth:`Scene.warmup_parameters`).
WARMUP_NX = 16
WARMUP_DT = 1e-4
#: ``steady_rtol`` of a warm-up's steady solve: a few fixed-point steps through the run's kernels.
WARMUP_STEADY_RTOL = 0.1


@dataclass
class SceneResult:
    """What a scene's run returns; :func:`ekflow.scenes.dataset.scene_dataset` stores it.

    Parameters
    ----------
    fields
        Per-particle 1-d arrays of one length (dimension ``particle``): ``x``, ``y``, (``z``),
        ``u``, ``v``, (``w``), ``p``, ``volume``, ``kind`` (int8: 0 fluid, 1 wall, 2 solid),
        optionally ``psi``, ``charge``, ...
    diagnostics
        0-d numbers: errors against the reference, iteration counts, ``n_steps``, ``t_final``.
    status
        ``ok``, ``failed``, ``diverged`` or ``clogged`` (a discharge whose pores filled: a
        physical end, with its time in ``reason``).
    reason
        Why, when the status is not ``ok`` (one line).
    failed_step
        The step at which the run diverged.
    series
        Optional 1-d time series (dimension ``time``); must include ``time`` when not empty.
    snapshots
        Optional fields at a few times: 2-d arrays (snapshot, particle), with the 1-d
        ``snapshot_time``; stored with dimensions ``snapshot`` and ``particle``.
    units, long_names
        Units and long names of any field, diagnostic or series, overriding the defaults.
    """

    fields: dict[str, np.ndarray]
    diagnostics: dict[str, float | int]
    status: str = "ok"
    reason: str = ""
    failed_step: int | None = None
    series: dict[str, np.ndarray] = field(default_factory=dict)
    snapshots: dict[str, np.ndarray] = field(default_factory=dict)
    units: dict[str, str] = field(default_factory=dict)
    long_names: dict[str, str] = field(default_factory=dict)


class Scene(abc.ABC):
    """Base class of every scene.

    Subclasses set the class attributes ``name``, ``description``, ``reference`` (what its
    errors are measured against, ``"none"`` when there is nothing) and ``parameters`` (a tuple
    of :class:`Parameter`, the shared ones built with :func:`shared_parameters`), and
    implement :meth:`run`. A scene that derives defaults (``dt`` from the stability limits)
    overrides :meth:`resolve` and calls ``super().resolve(overrides)`` first. A scene with a
    reference names its headline error: ``error_diagnostic`` (one of its diagnostics) and a
    one-line ``error_description``.
    """

    name: str = ""
    description: str = ""
    reference: str = "none"
    parameters: tuple[Parameter, ...] = ()
    # The 0-d diagnostic that ``ekflow report`` plots against wall time (None: no reference).
    error_diagnostic: str | None = None
    error_description: str = ""
    # An error that stays meaningful when the flow decays to nothing (relative to the initial
    # state), listed next to the headline error in stability tables; None: the headline one.
    stability_diagnostic: str | None = None
    # Diagnostics that ``ekflow report`` plots against the diagnostic ``trend_axis`` (one
    # panel each, a line per value of the other swept parameters); empty: no such figure.
    trend_diagnostics: tuple[str, ...] = ()
    trend_axis: str = ""

    def parameter(self, name: str) -> Parameter:
        """The parameter called ``name``; :class:`ParameterError` listing the allowed names."""
        for parameter in self.parameters:
            if parameter.name == name:
                return parameter
        hint = did_you_mean(name, self.parameter_names())
        raise ParameterError(
            f"unknown parameter {name!r}{hint} for scene {self.name!r}; allowed: {', '.join(self.parameter_names())}"
        )

    def parameter_names(self) -> list[str]:
        """The parameter names, in declaration order."""
        return [parameter.name for parameter in self.parameters]

    def resolve(self, overrides: Mapping[str, Any]) -> dict[str, Any]:
        """Every parameter's value: the overrides, validated, and the defaults for the rest.

        Parameters
        ----------
        overrides
            Parameter names to values (typed, or text as given on the command line).

        Returns
        -------
        dict
            Every declared parameter, in declaration order; ``None`` where the default is
            ``None`` and no value was given (a subclass derives those).

        Raises
        ------
        ParameterError
            An unknown name or a value that is not allowed (one line).
        """
        for name in overrides:
            self.parameter(name)  # refuses unknown names before any value is looked at
        resolved = {
            parameter.name: parameter.validate(overrides[parameter.name]) if parameter.name in overrides else parameter.default
            for parameter in self.parameters
        }
        _check_step_count(resolved)
        return resolved

    def estimated_particles(self, parameters: Mapping[str, Any]) -> int | None:
        """About how many particles a run of resolved ``parameters`` has, before it runs.

        ``None`` (the default): the scene gives no estimate, and a campaign cannot check the
        run's memory before it starts (:mod:`ekflow.campaigns.bounds`).
        """
        return None

    def estimated_dimension(self, parameters: Mapping[str, Any]) -> int:
        """The space dimension of a run of resolved ``parameters`` (its ``dim``, else 2)."""
        return int(parameters.get("dim") or 2)

    def estimated_cost(self, parameters: Mapping[str, Any]) -> float | None:
        """A number proportional to a run's time, before it runs: particles times steps.

        Only comparisons between runs of one scene use it (a campaign starts the costliest
        runs first). Particles: :meth:`estimated_particles`, else ``nx`` to the power
        ``dim`` (2 when the scene has none); steps: ``t_end / dt``, else ``t_end * nx`` (a
        time step proportional to the spacing). ``None``: the scene has no ``nx``.
        """
        nx = parameters.get("nx")
        if not isinstance(nx, int):
            return None
        particles = self.estimated_particles(parameters) or nx ** int(parameters.get("dim") or 2)
        t_end, dt = parameters.get("t_end"), parameters.get("dt")
        if isinstance(t_end, float) and isinstance(dt, float) and dt > 0:
            steps = max(1.0, t_end / dt)
        elif isinstance(t_end, float):
            steps = max(1.0, t_end * nx)
        else:
            steps = 1.0
        return float(particles) * steps

    def warmup_parameters(self, parameters: Mapping[str, Any]) -> dict[str, Any] | None:
        """Overrides for a tiny run that calls the same compiled kernels as ``parameters``.

        A campaign runs it on its workers before their first run, so that numba's
        compilation (or the loading of its cache) is not in any run's ``wall_time``. The
        default: every parameter kept but ``nx`` (at most :data:`WARMUP_NX`), two steps of
        ``dt`` (the run's own, else :data:`WARMUP_DT`, at most half the run's ``t_end`` where
        it has one: a run to steady state has none) as ``t_end`` where the scene marches in
        time, and a steady solve (method ``steady``) only to :data:`WARMUP_STEADY_RTOL`.
        ``None``: no warm-up (a scene without ``nx``: nothing here makes it smaller).
        """
        names = set(self.parameter_names())
        if "nx" not in names:
            return None
        warm = {name: value for name, value in parameters.items() if value is not None}
        warm["nx"] = min(int(parameters["nx"]), WARMUP_NX)
        if {"t_end", "dt"} <= names:
            dt = float(parameters.get("dt") or WARMUP_DT)
            t_end = parameters.get("t_end")
            warm["dt"] = dt if t_end is None else min(dt, float(t_end) / 2)
            warm["t_end"] = 2 * warm["dt"]
        if parameters.get("method") == "steady":
            warm["steady_rtol"] = WARMUP_STEADY_RTOL
        return warm

    def warmup_run(self, parameters: Mapping[str, Any]) -> tuple[str, dict[str, Any]] | None:
        """The scene and overrides of a tiny run that calls the same compiled kernels as ``parameters``.

        Default: this scene with :meth:`warmup_parameters`. A scene whose size comes from its
        input (a user's image) warms up through another scene with the same code paths.
        """
        warm = self.warmup_parameters(parameters)
        return None if warm is None else (self.name, warm)

    @abc.abstractmethod
    def run(self, parameters: dict[str, Any], progress: Progress | None = None) -> SceneResult:
        """Run the scene with resolved ``parameters``; call ``progress(fraction)`` now and then."""


SCENES: Registry[Scene] = Registry("scene")


def register_scene(scene: Scene) -> Scene:
    """Check that ``scene`` is well formed and add it to :data:`SCENES` under its name."""
    if not scene.name or not scene.description:
        raise TypeError(f"{type(scene).__name__}: a scene needs a name and a description")
    names = scene.parameter_names()
    duplicates = sorted({name for name in names if names.count(name) > 1})
    if duplicates:
        raise TypeError(f"scene {scene.name!r}: parameters declared twice: {', '.join(duplicates)}")
    return SCENES.add(scene.name, scene)


# The shared parameters of docs/design.md ("Scenes"), with the defaults a scene gets when it names
# no other. Each entry: kind, default, description, inclusive minimum, exclusive minimum,
# choices, units, meaning of a None default.
_SHARED: dict[str, dict[str, Any]] = {
    "nx": dict(kind=int, default=32, description="particles across the reference length", minimum=4),
    "Re": dict(kind=float, default=1.0, description="Reynolds number U L / nu", minimum=0.0, exclusive_minimum=True),
    "scheme": dict(kind=str, default="implicit2", description="time scheme", choices=TIME_SCHEMES),
    "operators": dict(
        kind=str, default="corrected", description="SPH operator family", choices=tuple(OPERATOR_FAMILIES.names())
    ),
    "frame": dict(kind=str, default="lagrangian", description="particles move with the flow or stay fixed", choices=FRAMES),
    "kernel": dict(kind=str, default=DEFAULT_KERNEL, description="smoothing kernel", choices=tuple(KERNELS.names())),
    "dt": dict(
        kind=float, default=None, description="time step (units L/U)", minimum=0.0, exclusive_minimum=True,
        none_means="from the stability limits",
    ),
    "t_end": dict(
        kind=float, default=1.0, description="final time (units L/U); a cap when steady_tol is set",
        minimum=0.0, exclusive_minimum=True,
    ),
    "steady_tol": dict(
        kind=float, default=None, description="stop once the relative velocity change per unit time is below this",
        minimum=0.0, exclusive_minimum=True, none_means="off, run to t_end",
    ),
}
SHARED_PARAMETER_NAMES = tuple(_SHARED)


def shared_parameters(*, omit: Iterable[str] = (), **settings: Any) -> tuple[Parameter, ...]:
    """The parameters every scene shares, with a scene's own defaults and ranges.

    Parameters
    ----------
    omit
        Shared names the scene has no use for (a Poisson–Boltzmann-only scene omits
        ``scheme``, ``Re``, ...).
    **settings
        Per shared name (``nx``, ``Re``, ``scheme``, ``operators``, ``frame``, ``kernel``,
        ``dt``, ``t_end``, ``steady_tol``), either the default alone, ``nx=50``, or

        - numeric names: ``(default, minimum)`` or ``(default, minimum, maximum)``, both
          inclusive, ``None`` keeping the standard bound: ``Re=(100.0, 0.01, 1e4)``;
        - choice names: ``(default, choices)`` with ``choices`` a subset of the standard
          ones: ``frame=("eulerian", ("eulerian",))``.

        ``dt=None`` and ``steady_tol=None`` (the standard defaults) mean "derived by the
        scene" and "off".

    Returns
    -------
    tuple of Parameter
        In the order of :data:`SHARED_PARAMETER_NAMES`, without the omitted ones.
    """
    omitted = set(omit)
    unknown = sorted((omitted | set(settings)) - set(_SHARED))
    if unknown:
        raise TypeError(f"not shared parameters: {', '.join(unknown)}; shared: {', '.join(_SHARED)}")
    both = sorted(omitted & set(settings))
    if both:
        raise TypeError(f"shared parameters both set and omitted: {', '.join(both)}")
    parameters = []
    for name, standard in _SHARED.items():
        if name in omitted:
            continue
        spec = dict(standard)
        if name in settings:
            spec.update(_setting(name, standard, settings[name]))
        parameters.append(Parameter(name=name, **spec))
    return tuple(parameters)


def _setting(name: str, standard: dict[str, Any], value: Any) -> dict[str, Any]:
    """The keys of the standard specification that one ``shared_parameters`` setting replaces."""
    if not isinstance(value, tuple):
        return {"default": value}
    if "choices" in standard:
        if len(value) != 2:
            raise TypeError(f"shared parameter {name!r}: give a default or (default, choices)")
        default, choices = value
        extra = sorted(set(choices) - set(standard["choices"]))
        if extra:
            raise TypeError(f"shared parameter {name!r}: {', '.join(extra)} not among {', '.join(standard['choices'])}")
        return {"default": default, "choices": tuple(choices)}
    if len(value) not in (2, 3):
        raise TypeError(f"shared parameter {name!r}: give a default, (default, minimum) or (default, minimum, maximum)")
    replaced: dict[str, Any] = {"default": value[0]}
    if value[1] is not None:
        replaced.update(minimum=value[1], exclusive_minimum=False)
    if len(value) == 3 and value[2] is not None:
        replaced["maximum"] = value[2]
    return replaced


# More steps than any run can take in a lifetime: a dt that gives more is a typo (5e-324).
MAX_STEPS = 10**9


def _check_step_count(parameters: Mapping[str, Any]) -> None:
    dt, t_end = parameters.get("dt"), parameters.get("t_end")
    if isinstance(dt, float) and isinstance(t_end, float) and t_end / dt > MAX_STEPS:
        raise ParameterError(
            f"parameter 'dt': {dt:g} gives {t_end / dt:.3g} steps to t_end {t_end:g}; "
            f"allowed: dt >= t_end / {MAX_STEPS:.0e} = {t_end / MAX_STEPS:.3g}"
        )


#: The solved particle fields; others may hold NaN by design (``psi_reference`` on walls).
SOLVED_FIELDS = ("u", "v", "w", "p", "psi", "charge")


def non_finite_field(fields: Mapping[str, Any]) -> str | None:
    """The first of :data:`SOLVED_FIELDS` in ``fields`` holding a NaN or an infinity, else None."""
    for name in SOLVED_FIELDS:
        if name in fields and not np.all(np.isfinite(np.asarray(fields[name], dtype=np.float64))):
            return name
    return None


def honest_status(result: SceneResult) -> SceneResult:
    """A result that claims ``ok`` or ``clogged`` with a non-finite particle field is ``diverged``.

    The flow scenes stop a run whose velocity or pressure stop being finite in the step loop
    (``solver.flow.integrate``); this check covers every scene, the PB-only and steady ones
    too, whatever field it stores.
    """
    if result.status not in RESULT_STATUSES:
        return result
    name = non_finite_field(result.fields)
    if name is None:
        return result
    return dataclasses.replace(result, status="diverged", reason=f"non-finite field {name!r}")


@functools.cache
def _blas_threads() -> ThreadpoolController:
    """The process's thread pools, found once: ``threadpool_limits`` looks for them on every
    call (2.7 ms against 0.1 ms, ``python benchmarks/campaign_overhead.py --run-file``: a
    twentieth of a Taylor–Green nx 16 run); the scenes' BLAS is loaded by the time the first
    run asks."""
    return ThreadpoolController()


def one_line(text: str) -> str:
    """``text`` with every run of whitespace, newlines included, made one space."""
    return " ".join(str(text).split())


def failure_reason(error: BaseException) -> str:
    """``"ExceptionType: message"`` on one line."""
    message = one_line(str(error))
    return f"{type(error).__name__}: {message}" if message else type(error).__name__


def run_scene(
    name: str, overrides: Mapping[str, Any] | None = None, progress: Progress | None = None, *, command: str | None = None
) -> tuple[xr.Dataset, SceneResult]:
    """Resolve, run and store one scene.

    Parameters
    ----------
    name
        A registered scene.
    overrides
        Parameter values (see :meth:`Scene.resolve`).
    progress
        Called with the fraction done, 0 to 1, by the scene now and then.
    command
        The command recorded in the dataset's ``history`` (default: the equivalent
        ``ekflow scene`` command line).

    The run uses one BLAS thread: BLAS does only the Krylov solvers' dot products here, and a
    threaded OpenBLAS made a dot of 5e4 numbers 8 times slower on 2 cores (2.3 ms against
    0.3 ms while numba and other runs kept the cores busy).

    Returns
    -------
    dataset, result
        The run's dataset and the result it was built from. An exception raised by the
        scene does not escape: the result is ``failed`` with the exception as ``reason``,
        and the dataset is still built.

    Raises
    ------
    UnknownNameError, ParameterError
        Bad input, before anything runs.
    """
    from ekflow.scenes.dataset import scene_dataset

    scene = SCENES[name]
    parameters = scene.resolve(overrides or {})
    start = time.perf_counter()
    try:
        # A copy: what the scene does to its dict must not change what the dataset records.
        with _blas_threads().limit(limits=1, user_api="blas"):
            result = scene.run(dict(parameters), progress)
        if not isinstance(result, SceneResult):
            raise TypeError(f"{type(scene).__name__}.run returned {type(result).__name__}, not SceneResult")
    except Exception as error:  # noqa: BLE001 - any failure of the numerics becomes status "failed"
        result = SceneResult(fields={}, diagnostics={}, status="failed", reason=failure_reason(error))
    wall_time = time.perf_counter() - start
    result = honest_status(result)
    result = dataclasses.replace(result, reason=one_line(result.reason))
    try:
        dataset = scene_dataset(scene, parameters, result, wall_time, command=command)
    except Exception as error:  # noqa: BLE001 - a malformed result must not lose the run's record
        result = SceneResult(fields={}, diagnostics={}, status="failed", reason=f"invalid result: {failure_reason(error)}")
        dataset = scene_dataset(scene, parameters, result, wall_time, command=command)
    return dataset, result
