"""The campaign file's one schema: load, validate, and return a :class:`Campaign`.

Everything is checked before anything runs or is written; every problem found is one line,
``FILE:LINE: FIELD: what is wrong; allowed: ...``, and all of them together are one
:class:`CampaignError` (one line each, in the file's order of fields). A field whose check
needs another (the parameters need the scene) is checked only once that one is right.
Parameter names, types and ranges are the scene's own (:class:`ekflow.scenes.Parameter`).
"""

from __future__ import annotations

import contextlib
import ipaddress
import numbers
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Sequence

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.paths import confinement_problem, expand_output
from ekflow.campaigns.task import OUTPUT_MODES
from ekflow.campaigns.yamlsafe import Document, FieldPath, load_document
from solver.registry import did_you_mean

TOP_KEYS = ("name", "scene", "parameters", "sweep", "cluster", "retries", "run_timeout", "output", "output_mode")
SWEEP_KEYS = ("grid", "zip")
CLUSTER_KEYS = ("workers", "threads_per_worker", "address", "slurm", "host")
SLURM_KEYS = ("cores", "memory", "jobs", "walltime", "queue", "account")
# A name becomes part of paths and titles: plain words only, no separators, no "..".
NAME_PATTERN = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")
DEFAULT_RETRIES = 1
DEFAULT_RUN_TIMEOUT = 3600.0
# The expansion is held in memory and each run is a task: far above any campaign yet run.
MAX_RUNS = 100_000
ADDRESS_SCHEMES = ("tcp", "tls", "ucx")
ADDRESS_ALLOWED = "allowed: tcp://HOST:PORT, tls://HOST:PORT or ucx://HOST:PORT with PORT 1-65535"
_HOSTNAME = re.compile(r"^(?=.{1,253}$)[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?(\.[A-Za-z0-9]([A-Za-z0-9-]{0,61}[A-Za-z0-9])?)*$")


@dataclass(frozen=True)
class ClusterSpec:
    """Where the runs go.

    Parameters
    ----------
    kind
        ``local`` (a dask LocalCluster on this machine), ``address`` (an existing scheduler)
        or ``slurm`` (a ``dask_jobqueue.SLURMCluster``).
    workers
        Local worker processes; ``None``: one per core, at most one per run.
    threads_per_worker
        Threads of each worker, and its ``NUMBA_NUM_THREADS``.
    threads_given
        Whether the file gave ``threads_per_worker``; when not, a local cluster of fewer
        workers than cores gives each the cores left (:func:`local_layout`).
    address
        The scheduler's address, for ``address``.
    host
        The address a cluster started here listens on; ``None``: 127.0.0.1 (local) or the
        network interface ``dask_jobqueue`` picks (a SLURM scheduler; its dashboard stays on
        127.0.0.1).
    slurm
        ``cores``, ``memory``, ``jobs``, ``walltime`` and optionally ``queue``, ``account``.
    """

    kind: str = "local"
    workers: int | None = None
    threads_per_worker: int = 1
    threads_given: bool = False
    address: str | None = None
    host: str | None = None
    slurm: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Campaign:
    """A validated campaign file.

    Parameters
    ----------
    name, scene
        The campaign's name (a plain identifier) and the registered scene it runs.
    parameters
        Fixed parameter values, typed by the scene.
    grid
        Swept parameters whose Cartesian product is run, each with its distinct typed values.
    zip
        Parameters varied together (lists of equal length), crossed with the grid.
    cluster, retries, run_timeout, output
        See the README's campaign section.
    output_mode
        Who writes the run files: ``shared`` (the workers, which must see ``output``),
        ``driver`` (the campaign process, from the datasets the workers return) or ``auto``
        (each worker as it sees ``output``; :mod:`ekflow.campaigns.task`).
    source, text
        The file's name and its text (copied into the output folder).
    """

    name: str
    scene: str
    parameters: dict[str, Any]
    grid: dict[str, tuple]
    zip: dict[str, tuple]
    cluster: ClusterSpec
    retries: int
    run_timeout: float
    output: Path
    output_mode: str = "auto"
    source: str = ""
    text: str = ""


def load_campaign(path: Path | str, output: Path | str | None = None, overrides: Sequence[str] = ()) -> Campaign:
    """Read and validate a campaign file.

    Parameters
    ----------
    path
        The YAML file.
    output
        An output folder given on the command line (``ekflow run --output``): it replaces the
        file's ``output`` and may be anywhere. The file's own ``output`` must lie below the
        file's folder or the current folder (:mod:`ekflow.campaigns.paths`).
    overrides
        ``KEY=VALUE`` settings from the command line (:mod:`ekflow.campaigns.overrides`).

    Returns
    -------
    Campaign
        Its expanded runs come from :func:`ekflow.campaigns.expand.expand_runs`.

    Raises
    ------
    CampaignError
        Every problem found, one line each naming the field (and its line in the file).
    """
    from ekflow.campaigns.overrides import apply_overrides

    return validate_document(apply_overrides(load_document(path), overrides), output=output)


class _Problems:
    """The errors found so far; :meth:`check` records a :class:`CampaignError` and goes on."""

    def __init__(self) -> None:
        self.errors: list[str] = []

    @contextlib.contextmanager
    def check(self) -> Iterator[None]:
        try:
            yield
        except CampaignError as error:
            self.errors.append(str(error))

    def raise_any(self) -> None:
        if self.errors:
            raise CampaignError("\n".join(dict.fromkeys(self.errors)))


def validate_document(document: Document, *, output: Path | str | None = None) -> Campaign:
    """Validate parsed campaign data; see :func:`load_campaign` (``output`` as there).

    Raises
    ------
    CampaignError
        Every problem found, one line each.
    """
    from ekflow.scenes import SCENES
    from solver.registry import UnknownNameError

    data = document.data
    if not isinstance(data, dict):
        raise document.error((), "a campaign file must be a mapping with name, scene and sweep")
    problems = _Problems()
    for key in data:
        with problems.check():
            _refuse_unknown(document, (), {key: None}, TOP_KEYS)
    for required in ("name", "scene", "sweep"):
        if required not in data:
            problems.errors.append(str(document.error((required,), f"missing; a campaign needs {', '.join(('name', 'scene', 'sweep'))}")))
    name = scene_name = scene = None
    with problems.check():
        if "name" in data:
            name = _text(document, ("name",), data["name"])
            if not NAME_PATTERN.match(name):
                name = None
                raise document.error(
                    ("name",), f"{data['name']!r} is not a plain identifier; allowed: a letter, then letters, digits, _ or -"
                )
    with problems.check():
        if "scene" in data:
            scene_name = _text(document, ("scene",), data["scene"])
            try:
                scene = SCENES[scene_name]
            except UnknownNameError as error:
                raise document.error(("scene",), str(error)) from None
    parameters: dict[str, Any] = {}
    grid: dict[str, tuple] = {}
    zipped: dict[str, tuple] = {}
    if scene is not None:
        parameters = _fixed_parameters(document, scene, data.get("parameters", {}), problems)
        if "sweep" in data:
            grid, zipped = _sweep(document, scene, data["sweep"], problems)
        for swept in (*grid, *zipped):
            if swept in parameters:
                section = "grid" if swept in grid else "zip"
                problems.errors.append(str(document.error(
                    ("sweep", section, swept), f"parameter {swept!r} is also fixed in parameters; give it in one place"
                )))
        with problems.check():
            _check_run_count(document, grid, zipped)
    output_path = None
    with problems.check():
        if output is not None:
            output_path = expand_output(output)
        elif name is not None or "output" in data:
            output_path = expand_output(_text(document, ("output",), data.get("output", f"results/{name}")))
            problem = confinement_problem(output_path, document.source)
            if problem:
                raise document.error(("output",), problem)
    cluster = retries = run_timeout = None
    with problems.check():
        cluster = _cluster(document, data.get("cluster", {}))
    with problems.check():
        retries = _integer(document, ("retries",), data.get("retries", DEFAULT_RETRIES), minimum=0)
    with problems.check():
        run_timeout = _number(document, ("run_timeout",), data.get("run_timeout", DEFAULT_RUN_TIMEOUT))
    problems.errors.sort(key=lambda line: _line_of(line, document.source))
    problems.raise_any()
    return Campaign(
        name=name,
        scene=scene_name,
        parameters=parameters,
        grid=grid,
        zip=zipped,
        cluster=cluster,
        retries=retries,
        run_timeout=run_timeout,
        output=output_path,
        output_mode=_choice(document, ("output_mode",), data.get("output_mode", "auto"), OUTPUT_MODES),
        source=document.source,
        text=document.text,
    )


def _line_of(message: str, source: str) -> int:
    """The line number at the start of ``FILE:LINE: ...`` (0 when there is none)."""
    rest = message[len(source) + 1 :] if message.startswith(source + ":") else ""
    number = rest.split(":", 1)[0]
    return int(number) if number.isdigit() else 0


def _fixed_parameters(document: Document, scene: Any, given: Any, problems: _Problems) -> dict[str, Any]:
    if given is None:
        return {}
    if not isinstance(given, dict):
        problems.errors.append(str(document.error(("parameters",), "must be a mapping of parameter names to values")))
        return {}
    parameters = {}
    for key, value in given.items():
        with problems.check():
            parameters[key] = _parameter_value(document, scene, ("parameters", key), key, value)
    return parameters


def _sweep(document: Document, scene: Any, sweep: Any, problems: _Problems) -> tuple[dict[str, tuple], dict[str, tuple]]:
    if not isinstance(sweep, dict):
        problems.errors.append(str(document.error(("sweep",), "must be a mapping with grid and/or zip")))
        return {}, {}
    for key in sweep:
        with problems.check():
            _refuse_unknown(document, ("sweep",), {key: None}, SWEEP_KEYS)
    sections: dict[str, dict[str, tuple]] = {}
    failed = len(problems.errors)
    for section in SWEEP_KEYS:
        given = sweep.get(section, {})
        if given is None:
            given = {}
        sections[section] = {}
        if not isinstance(given, dict):
            problems.errors.append(str(document.error(("sweep", section), "must be a mapping of parameter names to lists of values")))
            continue
        for key, values in given.items():
            with problems.check():
                sections[section][key] = _value_list(document, scene, ("sweep", section, key), key, values)
    grid, zipped = sections["grid"], sections["zip"]
    if len(problems.errors) > failed:
        return grid, zipped  # the checks across lists would only repeat what is wrong
    with problems.check():
        _check_sweep_shape(document, grid, zipped)
    return grid, zipped


def _check_sweep_shape(document: Document, grid: dict[str, tuple], zipped: dict[str, tuple]) -> None:
    if not grid and not zipped:
        raise document.error(("sweep",), "empty; give sweep.grid and/or sweep.zip with at least one parameter")
    for key in zipped:
        if key in grid:
            raise document.error(("sweep", "zip", key), f"parameter {key!r} is also in sweep.grid; sweep it in one place")
    lengths = {key: len(values) for key, values in zipped.items()}
    first = next(iter(lengths), None)
    for key, length in lengths.items():
        if length != lengths[first]:
            raise document.error(
                ("sweep", "zip", key),
                f"{length} values, but sweep.zip.{first} has {lengths[first]}; zipped lists must have equal length",
            )


def _value_list(document: Document, scene: Any, path: FieldPath, key: str, values: Any) -> tuple:
    from ekflow.scenes import ParameterError

    try:
        scene.parameter(key)  # an unknown name is the name's fault, not its first value's
    except ParameterError as error:
        raise document.error(path, str(error)) from None
    if not isinstance(values, list):
        raise document.error(path, f"must be a list of values, e.g. [{_example(scene, key)}]")
    if not values:
        raise document.error(path, "empty list; give at least one value")
    typed = [_parameter_value(document, scene, path + (index,), key, value) for index, value in enumerate(values)]
    if path[1] == "grid":
        # A grid value given twice is every run of its row given twice. A zip list may repeat
        # a value (dt: [0.01, 0.01, 0.005] with different nx); a repeated zip *row* is the
        # same run twice, which expand_runs refuses. Linear: a dict of the values seen.
        seen: dict[Any, int] = {}
        for index, value in enumerate(typed):
            if value in seen:
                raise document.error(path + (index,), f"value {value!r} is given twice; give each value once")
            seen[value] = index
    return tuple(typed)


def _check_run_count(document: Document, grid: dict[str, tuple], zipped: dict[str, tuple]) -> None:
    count = 1
    for values in grid.values():
        count *= len(values)
    if zipped:
        count *= len(next(iter(zipped.values())))
    if count > MAX_RUNS:
        raise document.error(("sweep",), f"{count} runs; allowed: at most {MAX_RUNS} runs in one campaign (split it)")


def _parameter_value(document: Document, scene: Any, path: FieldPath, key: str, value: Any) -> Any:
    from ekflow.scenes import ParameterError

    try:
        parameter = scene.parameter(key)
        if isinstance(value, (list, dict)):
            raise ParameterError(f"parameter {key!r} needs one value, not a {type(value).__name__}")
        return parameter.validate(value)
    except ParameterError as error:
        raise document.error(path, str(error)) from None


def _example(scene: Any, key: str) -> str:
    try:
        default = scene.parameter(key).default
    except ValueError:
        return "..."
    return "..." if default is None else str(default)


def _cluster(document: Document, cluster: Any) -> ClusterSpec:
    if cluster is None:
        return ClusterSpec()
    if not isinstance(cluster, dict):
        raise document.error(("cluster",), "must be a mapping: {workers, threads_per_worker}, {address} or {slurm}")
    _refuse_unknown(document, ("cluster",), cluster, CLUSTER_KEYS)
    threads = _integer(document, ("cluster", "threads_per_worker"), cluster.get("threads_per_worker", 1), minimum=1)
    host = None
    if "host" in cluster:
        host = _text(document, ("cluster", "host"), cluster["host"])
        if not _valid_host(host):
            raise document.error(("cluster", "host"), f"{host!r} is not an IP address or host name; allowed: e.g. 127.0.0.1, 0.0.0.0")
    if "address" in cluster:
        for other in ("workers", "slurm", "threads_per_worker", "host"):
            if other in cluster:
                raise document.error(("cluster", other), "not allowed with cluster.address; the scheduler's workers decide")
        return ClusterSpec(kind="address", address=_address(document, cluster["address"]))
    if "slurm" in cluster:
        if "workers" in cluster:
            raise document.error(("cluster", "workers"), "not allowed with cluster.slurm; use slurm.jobs")
        return ClusterSpec(
            kind="slurm", threads_per_worker=threads, host=host, slurm=_slurm(document, cluster["slurm"], threads)
        )
    workers = cluster.get("workers")
    if workers is not None:
        workers = _integer(document, ("cluster", "workers"), workers, minimum=1)
    given = "threads_per_worker" in cluster
    return ClusterSpec(kind="local", workers=workers, threads_per_worker=threads, threads_given=given, host=host)


def _address(document: Document, value: Any) -> str:
    """A scheduler address ``SCHEME://HOST:PORT``, checked before anything connects or is written."""
    path = ("cluster", "address")
    address = _text(document, path, value)
    scheme, separator, rest = address.partition("://")
    if not separator or scheme not in ADDRESS_SCHEMES:
        raise document.error(path, f"{address!r} has no scheme of {', '.join(ADDRESS_SCHEMES)}; {ADDRESS_ALLOWED}")
    host, colon, port = rest.rpartition(":")
    if not colon or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise document.error(path, f"{address!r} has no port 1-65535; {ADDRESS_ALLOWED}")
    if not _valid_host(host):
        raise document.error(path, f"{address!r}: {host!r} is not a host name or IP address; {ADDRESS_ALLOWED}")
    return address


def _valid_host(host: str) -> bool:
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
        try:
            return isinstance(ipaddress.ip_address(host), ipaddress.IPv6Address)
        except ValueError:
            return False
    try:
        ipaddress.ip_address(host)
        return True
    except ValueError:
        return bool(_HOSTNAME.match(host))


def _slurm(document: Document, slurm: Any, threads: int) -> dict[str, Any]:
    path = ("cluster", "slurm")
    if not isinstance(slurm, dict):
        raise document.error(path, f"must be a mapping with {', '.join(SLURM_KEYS)}")
    _refuse_unknown(document, path, slurm, SLURM_KEYS)
    for required in ("cores", "memory"):
        if required not in slurm:
            raise document.error(path + (required,), "missing; cluster.slurm needs cores and memory")
    cores = _integer(document, path + ("cores",), slurm["cores"], minimum=1)
    if cores % threads:
        raise document.error(
            path + ("cores",), f"{cores} cores do not split into workers of threads_per_worker = {threads}; give a multiple"
        )
    settings: dict[str, Any] = {
        "cores": cores,
        "memory": _text(document, path + ("memory",), slurm["memory"]),
        "jobs": _integer(document, path + ("jobs",), slurm.get("jobs", 1), minimum=1),
        "walltime": _text(document, path + ("walltime",), slurm.get("walltime", "01:00:00")),
    }
    if not re.match(r"^(\d+-)?\d+(:\d{2}){0,2}$", settings["walltime"]):
        raise document.error(path + ("walltime",), f"{settings['walltime']!r} is not a walltime like \"02:00:00\" (quote it)")
    for optional in ("queue", "account"):
        if optional in slurm:
            settings[optional] = _text(document, path + (optional,), slurm[optional])
    return settings


def _refuse_unknown(document: Document, path: FieldPath, given: dict, allowed: tuple[str, ...]) -> None:
    for key in given:
        if key not in allowed:
            raise document.error(path + (key,), f"unknown key{did_you_mean(key, allowed)}; allowed: {', '.join(allowed)}")


def _text(document: Document, path: FieldPath, value: Any) -> str:
    if not isinstance(value, str) or not value.strip():
        raise document.error(path, f"{value!r} is not allowed; it must be non-empty text")
    if "\n" in value or "\x00" in value:
        raise document.error(path, "must be one line of text")
    return value.strip()


def _choice(document: Document, path: FieldPath, value: Any, allowed: tuple[str, ...]) -> str:
    if not isinstance(value, str) or value not in allowed:
        raise document.error(path, f"{value!r} is not allowed; allowed: {', '.join(allowed)}")
    return value


def _integer(document: Document, path: FieldPath, value: Any, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise document.error(path, f"{value!r} is not an integer; allowed: integer >= {minimum}")
    if value < minimum:
        raise document.error(path, f"{value} is out of range; allowed: integer >= {minimum}")
    return int(value)


def _number(document: Document, path: FieldPath, value: Any) -> float:
    if isinstance(value, str):
        try:
            value = float(value)  # YAML 1.1 reads 1e3 as text
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not float(value) == float(value):
        raise document.error(path, f"{value!r} is not a number; allowed: seconds > 0")
    if not 0 < float(value) < float("inf"):
        raise document.error(path, f"{value} is out of range; allowed: seconds > 0")
    return float(value)


def default_workers(spec: ClusterSpec, runs: int) -> int:
    """Local workers: as given, else one per ``threads_per_worker`` cores; never more than runs.

    Never more than the cores hold either (``workers x threads_per_worker <= cores``): more
    processes than cores only share them, each run slower, and all of them in memory at once.
    """
    cores = os.cpu_count() or 1
    fit = max(1, cores // spec.threads_per_worker)
    workers = min(spec.workers, fit) if spec.workers is not None else fit
    return max(1, min(workers, runs))


def local_layout(spec: ClusterSpec, runs: int) -> tuple[int, int]:
    """Local workers and numba threads in each: ``workers x threads <= cores``.

    The workers are :func:`default_workers`; the threads are ``threads_per_worker`` when the
    campaign gives it, else the cores shared out among the workers (a campaign of one run
    runs it on every core).
    """
    workers = default_workers(spec, runs)
    if spec.threads_given:
        return workers, spec.threads_per_worker
    return workers, max(1, (os.cpu_count() or 1) // workers)
