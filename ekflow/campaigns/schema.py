"""The campaign file's one schema: load, validate, and return a :class:`Campaign`.

Everything is checked before anything runs or is written; the first problem found is a
:class:`CampaignError` of one line, ``FILE:LINE: FIELD: what is wrong; allowed: ...``.
Parameter names, types and ranges are the scene's own (:class:`ekflow.scenes.Parameter`).
"""

from __future__ import annotations

import ipaddress
import numbers
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ekflow.campaigns.paths import confinement_problem, expand_output
from ekflow.campaigns.task import OUTPUT_MODES
from ekflow.campaigns.yamlsafe import Document, FieldPath, load_document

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


def load_campaign(path: Path | str, output: Path | str | None = None) -> Campaign:
    """Read and validate a campaign file.

    Parameters
    ----------
    path
        The YAML file.
    output
        An output folder given on the command line (``ekflow run --output``): it replaces the
        file's ``output`` and may be anywhere. The file's own ``output`` must lie below the
        file's folder or the current folder (:mod:`ekflow.campaigns.paths`).

    Returns
    -------
    Campaign
        Its expanded runs come from :func:`ekflow.campaigns.expand.expand_runs`.

    Raises
    ------
    CampaignError
        The first problem, in one line naming the field (and its line in the file).
    """
    return validate_document(load_document(path), output=output)


def validate_document(document: Document, *, output: Path | str | None = None) -> Campaign:
    """Validate parsed campaign data; see :func:`load_campaign` (``output`` as there)."""
    from ekflow.scenes import SCENES
    from solver.registry import UnknownNameError

    data = document.data
    if not isinstance(data, dict):
        raise document.error((), "a campaign file must be a mapping with name, scene and sweep")
    _refuse_unknown(document, (), data, TOP_KEYS)
    for required in ("name", "scene", "sweep"):
        if required not in data:
            raise document.error((required,), f"missing; a campaign needs {', '.join(('name', 'scene', 'sweep'))}")
    name = _text(document, ("name",), data["name"])
    if not NAME_PATTERN.match(name):
        raise document.error(
            ("name",), f"{name!r} is not a plain identifier; allowed: a letter, then letters, digits, _ or -"
        )
    scene_name = _text(document, ("scene",), data["scene"])
    try:
        scene = SCENES[scene_name]
    except UnknownNameError as error:
        raise document.error(("scene",), str(error)) from None
    parameters = _fixed_parameters(document, scene, data.get("parameters", {}))
    grid, zipped = _sweep(document, scene, data["sweep"])
    for swept in (*grid, *zipped):
        if swept in parameters:
            section = "grid" if swept in grid else "zip"
            raise document.error(
                ("sweep", section, swept), f"parameter {swept!r} is also fixed in parameters; give it in one place"
            )
    _check_run_count(document, grid, zipped)
    if output is not None:
        output_path = expand_output(output)
    else:
        output_path = expand_output(_text(document, ("output",), data.get("output", f"results/{name}")))
        problem = confinement_problem(output_path, document.source)
        if problem:
            raise document.error(("output",), problem)
    return Campaign(
        name=name,
        scene=scene_name,
        parameters=parameters,
        grid=grid,
        zip=zipped,
        cluster=_cluster(document, data.get("cluster", {})),
        retries=_integer(document, ("retries",), data.get("retries", DEFAULT_RETRIES), minimum=0),
        run_timeout=_number(document, ("run_timeout",), data.get("run_timeout", DEFAULT_RUN_TIMEOUT)),
        output=output_path,
        output_mode=_choice(document, ("output_mode",), data.get("output_mode", "auto"), OUTPUT_MODES),
        source=document.source,
        text=document.text,
    )


def _fixed_parameters(document: Document, scene: Any, given: Any) -> dict[str, Any]:
    if given is None:
        return {}
    if not isinstance(given, dict):
        raise document.error(("parameters",), "must be a mapping of parameter names to values")
    return {key: _parameter_value(document, scene, ("parameters", key), key, value) for key, value in given.items()}


def _sweep(document: Document, scene: Any, sweep: Any) -> tuple[dict[str, tuple], dict[str, tuple]]:
    if not isinstance(sweep, dict):
        raise document.error(("sweep",), "must be a mapping with grid and/or zip")
    _refuse_unknown(document, ("sweep",), sweep, SWEEP_KEYS)
    sections: dict[str, dict[str, tuple]] = {}
    for section in SWEEP_KEYS:
        given = sweep.get(section, {})
        if given is None:
            given = {}
        if not isinstance(given, dict):
            raise document.error(("sweep", section), "must be a mapping of parameter names to lists of values")
        sections[section] = {
            key: _value_list(document, scene, ("sweep", section, key), key, values) for key, values in given.items()
        }
    grid, zipped = sections["grid"], sections["zip"]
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
    return grid, zipped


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
            raise document.error(path + (key,), f"unknown key; allowed: {', '.join(allowed)}")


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
