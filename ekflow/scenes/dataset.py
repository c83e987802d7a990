"""A run's dataset (docs/design.md, "The run dataset"): the contract with campaigns and notebooks.

Dimension ``particle`` for the fields, with the positions ``x``, ``y`` (``z``) as its
coordinates; ``t`` for the series (a scene returns them under ``time``); (``snapshot``,
``particle``) for fields saved at a few times (coordinate ``snapshot_time``); 0-d variables
for the diagnostics and ``wall_time``. Where the particles move (the Lagrangian frame), each
snapshot has its own positions: ``snapshot_x``, ``snapshot_y`` (``snapshot_z``) on
(``snapshot``, ``particle``) are then auxiliary coordinates, and the ``coordinates``
attribute of every snapshot field names them (with ``snapshot_time``) instead of ``x``, ``y``,
which are the positions at the end of the run. The file follows CF-1.11 (checked by the IOOS
compliance-checker in the tests): every variable has ``units`` and ``long_name``, ``kind``
carries ``flag_values`` and ``flag_meanings``, coordinates carry no ``_FillValue``.

Units. The equations are solved in units of a length L, a speed U, L/U for time, rho U^2 for
pressure and kT/e for potentials, so most quantities are numbers: their ``units`` is ``"1"``,
CF's unit of a dimensionless number, and ``reference_scale`` names the scale they are measured
in (``"L"``, ``"U"``, ...). No CF standard name applies to such scaled quantities (the table's
names carry dimensional canonical units), so none is given. The series' time is ``t``, not
``time``: CF reserves ``time`` for a dimensional time with a reference date ("s since ...").
"""

from __future__ import annotations

import json
import numbers
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from ekflow.provenance import provenance

if TYPE_CHECKING:
    import xarray as xr

    from ekflow.scenes.scene import Scene, SceneResult

# Units and long names of the standard names. Everything is dimensionless (lengths by L,
# velocities by U, time by L/U, pressure by rho U^2, potentials by kT/e), hence "1".
STANDARD_VARIABLES: dict[str, tuple[str, str]] = {
    "x": ("1", "x coordinate (units of L)"),
    "y": ("1", "y coordinate (units of L)"),
    "z": ("1", "z coordinate (units of L)"),
    "u": ("1", "velocity along x (units of U)"),
    "v": ("1", "velocity along y (units of U)"),
    "w": ("1", "velocity along z (units of U)"),
    "p": ("1", "pressure, osmotic part included (units of rho U^2)"),
    "psi": ("1", "double-layer potential (units of kT/e)"),
    "charge": ("1", "charge density rho_e = -kappa^2 f(psi) (lap psi = -rho_e)"),
    "volume": ("1", "particle volume (units of L^dim)"),
    "kind": ("1", "particle kind"),
    "t": ("1", "time (units of L/U)"),
    "snapshot_time": ("1", "time of the snapshot (units of L/U)"),
    "snapshot_x": ("1", "x coordinate of the particle at the snapshot (units of L)"),
    "snapshot_y": ("1", "y coordinate of the particle at the snapshot (units of L)"),
    "snapshot_z": ("1", "z coordinate of the particle at the snapshot (units of L)"),
    "wall_time": ("s", "wall-clock time of the run"),
    "n_steps": ("1", "number of time steps"),
    "t_final": ("1", "time reached (units of L/U)"),
}
#: The scale each standard variable is measured in (attribute ``reference_scale``).
REFERENCE_SCALES: dict[str, str] = {
    "x": "L", "y": "L", "z": "L", "u": "U", "v": "U", "w": "U", "p": "rho U^2", "psi": "kT/e",
    "charge": "e n_0 (kappa^2 in units of 1/L^2)", "volume": "L^dim", "t": "L/U", "snapshot_time": "L/U",
    "snapshot_x": "L", "snapshot_y": "L", "snapshot_z": "L", "t_final": "L/U",
}
#: Particle positions: the coordinates of dimension ``particle``.
POSITION_NAMES = ("x", "y", "z")
#: Particle positions at each snapshot, where the particles move: coordinates of (snapshot, particle).
SNAPSHOT_POSITION_NAMES = tuple(f"snapshot_{name}" for name in POSITION_NAMES)
#: The series' time coordinate in the file (a scene returns it as ``time``).
SERIES_TIME = "t"
KIND_MEANINGS = ("fluid", "wall", "solid")
RESERVED_NAMES = ("wall_time",)


class InvalidResultError(ValueError):
    """A :class:`SceneResult` that cannot be stored as the dataset contract says."""


def scene_dataset(
    scene: Scene, parameters: Mapping[str, Any], result: SceneResult, wall_time: float, *, command: str | None = None
) -> xr.Dataset:
    """The dataset of one run.

    Parameters
    ----------
    scene
        The scene that ran.
    parameters
        Every resolved parameter (stored as JSON in the ``parameters`` attribute).
    result
        What the run returned.
    wall_time
        Seconds the run took.
    command
        The command for ``history``; default: the equivalent ``ekflow scene`` command line.

    Returns
    -------
    xarray.Dataset
        Ready for :func:`ekflow.storage.write_netcdf_atomically` (no ``None`` or bool
        attributes, bools stored as int8).

    Raises
    ------
    InvalidResultError
        Fields of unequal length, a series without ``time``, a name used twice, ...
    """
    import xarray as xr  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    fields = {name: _array(name, values) for name, values in result.fields.items()}
    series = {name: _array(name, values) for name, values in result.series.items()}
    snapshots = _snapshots(result.snapshots, len(next(iter(fields.values()))) if fields else 0)
    diagnostics = {name: _scalar(name, value) for name, value in result.diagnostics.items()}
    _check(result, fields, series, diagnostics)
    variables: dict[str, xr.Variable] = {}
    # Variables, not DataArrays: nothing to align, a third of the time of building a run file
    for name, values in fields.items():
        variables[name] = xr.Variable(("particle",), values)
    coordinates = {SERIES_TIME: xr.Variable((SERIES_TIME,), series.pop("time"))} if series else {}
    for name, values in series.items():
        variables[name] = xr.Variable((SERIES_TIME,), values)
    if snapshots:
        coordinates["snapshot_time"] = xr.Variable(("snapshot",), snapshots.pop("snapshot_time"))
    for name, values in snapshots.items():
        variables[name] = xr.Variable(("snapshot", "particle"), values)
    for name, value in diagnostics.items():
        variables[name] = xr.Variable((), value)
    variables["wall_time"] = xr.Variable((), np.float64(wall_time))
    dataset = xr.Dataset(variables, coords=coordinates)
    dataset = dataset.set_coords([name for name in (*POSITION_NAMES, *SNAPSHOT_POSITION_NAMES) if name in dataset])
    moving = [name for name in SNAPSHOT_POSITION_NAMES if name in dataset.variables]
    if moving:
        # a snapshot field is located by its own positions, not by x, y (those of the end)
        located = " ".join(["snapshot_time", *moving])
        for name in dataset.data_vars:
            if dataset.variables[name].dims == ("snapshot", "particle"):
                dataset.variables[name].encoding["coordinates"] = located
    for name in dataset.variables:
        key = "time" if name == SERIES_TIME else str(name)  # the scene's own name for it
        default_units, default_long_name = STANDARD_VARIABLES.get(str(name), ("1", str(name).replace("_", " ")))
        dataset.variables[name].attrs["units"] = result.units.get(key, default_units)
        dataset.variables[name].attrs["long_name"] = result.long_names.get(key, default_long_name)
        if str(name) in REFERENCE_SCALES and dataset.variables[name].attrs["units"] == "1":
            dataset.variables[name].attrs["reference_scale"] = REFERENCE_SCALES[str(name)]
    if "kind" in dataset:
        # CF flags: a reader learns what 0, 1 and 2 mean from the file itself.
        dataset.variables["kind"].attrs["flag_values"] = np.arange(len(KIND_MEANINGS), dtype=np.int8)
        dataset.variables["kind"].attrs["flag_meanings"] = " ".join(KIND_MEANINGS)
    title = f"ekflow scene {scene.name}: {scene.description}"
    dataset.attrs.update(provenance(title, command or scene_command(scene.name, parameters)))
    dataset.attrs.update(
        scene=scene.name,
        reference=scene.reference,
        parameters=parameters_json(parameters),
        status=result.status,
        reason=result.reason,
        failed_step=np.int64(-1 if result.failed_step is None else result.failed_step),
    )
    return dataset


def parameters_json(parameters: Mapping[str, Any]) -> str:
    """JSON of the resolved parameters (``None`` as ``null``), in declaration order."""
    return json.dumps(dict(parameters), default=_json_value, allow_nan=False)


def scene_command(name: str, parameters: Mapping[str, Any]) -> str:
    """The ``ekflow scene`` command line that reproduces a run with these parameters."""
    settings = " ".join(f"--set {key}={_command_value(value)}" for key, value in parameters.items())
    return f"ekflow scene {name} {settings}".rstrip()


def _command_value(value: Any) -> str:
    if value is None:
        return "none"
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def _json_value(value: Any) -> Any:
    # numpy scalars from a scene's derived defaults: json knows np.float64 but not np.int64.
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"parameter value {value!r} of type {type(value).__name__} is not JSON")


def _array(name: str, values: Any) -> np.ndarray:
    array = np.asarray(values)
    if array.ndim != 1:
        raise InvalidResultError(f"{name!r} must be 1-d, got shape {array.shape}")
    if array.dtype.kind == "b":
        return array.astype(np.int8)  # netCDF has no bool
    if array.dtype.kind not in "iuf":
        raise InvalidResultError(f"{name!r} must be numeric, got dtype {array.dtype}")
    if name == "kind":
        if array.dtype.kind == "f" or (array.size and not np.isin(array, np.arange(len(KIND_MEANINGS))).all()):
            raise InvalidResultError("'kind' must hold the integers 0 (fluid), 1 (wall), 2 (solid)")
        return array.astype(np.int8)
    return array


def _snapshots(snapshots: Mapping[str, Any], n_particles: int) -> dict[str, np.ndarray]:
    """``snapshot_time`` (1-d) and the (snapshot, particle) arrays, checked."""
    if not snapshots:
        return {}
    if "snapshot_time" not in snapshots:
        raise InvalidResultError("snapshots must include 'snapshot_time'")
    times = _array("snapshot_time", snapshots["snapshot_time"])
    arrays = {"snapshot_time": times}
    for name, values in snapshots.items():
        if name == "snapshot_time":
            continue
        array = np.asarray(values)
        if array.shape != (times.shape[0], n_particles):
            raise InvalidResultError(f"snapshot {name!r} must have shape ({times.shape[0]}, {n_particles}), got {array.shape}")
        if array.dtype.kind not in "iuf":
            raise InvalidResultError(f"snapshot {name!r} must be numeric, got dtype {array.dtype}")
        arrays[name] = array
    return arrays


def _scalar(name: str, value: Any) -> np.generic:
    if isinstance(value, (bool, np.bool_)):
        return np.int8(value)
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, numbers.Integral):
        return np.int64(value)
    if isinstance(value, numbers.Real):
        return np.float64(value)
    raise InvalidResultError(f"diagnostic {name!r} must be a number, got {type(value).__name__}")


def _check(
    result: SceneResult, fields: dict[str, np.ndarray], series: dict[str, np.ndarray], diagnostics: dict[str, Any]
) -> None:
    from ekflow.scenes.scene import STATUSES

    if result.status not in STATUSES:
        raise InvalidResultError(f"status {result.status!r} is not one of {', '.join(STATUSES)}")
    if result.failed_step is not None and not isinstance(result.failed_step, numbers.Integral):
        raise InvalidResultError(f"failed_step must be an integer or None, got {result.failed_step!r}")
    for group, arrays, dimension in (("fields", fields, "particle"), ("series", series, "time")):
        lengths = {name: len(array) for name, array in arrays.items()}
        if len(set(lengths.values())) > 1:
            raise InvalidResultError(f"{group} must share the {dimension} dimension; lengths: {lengths}")
    if series and "time" not in series:
        raise InvalidResultError("series must include 'time'")
    names = [*fields, *series, *diagnostics, *result.snapshots]
    repeated = sorted({name for name in names if names.count(name) > 1} | (set(names) & set(RESERVED_NAMES)))
    if repeated:
        raise InvalidResultError(f"names used twice or reserved: {', '.join(repeated)}")
    unknown = sorted((set(result.units) | set(result.long_names)) - set(names) - set(RESERVED_NAMES))
    if unknown:
        raise InvalidResultError(f"units or long names given for variables that do not exist: {', '.join(unknown)}")
    for name in names:
        if not isinstance(name, str) or not name or name[0].isdigit() or "/" in name:
            raise InvalidResultError(f"{name!r} is not a netCDF variable name")
