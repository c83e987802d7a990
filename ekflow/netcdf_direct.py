"""netCDF-4 files of small in-memory datasets, written straight through the netCDF4 library.

A run file is tens of variables of a few kilobytes each. :meth:`xarray.Dataset.to_netcdf`
spends a third of such a write in its backend store's machinery (a cached file handle, locks
and a wrapper for each variable's write) rather than in the netCDF library, and netCDF4's own
``[...]`` another part in Python: a Taylor–Green nx 16 run file (25 variables, 37 kB) takes
1.6 times as long that way as here (``python benchmarks/campaign_overhead.py --run-file``;
interleaved medians, 34.0 against 21.4 ms on the shared 2 cores), against 25–60 ms for the run
itself.

:func:`write_netcdf4` keeps xarray's own CF encoding (:func:`xarray.conventions.encode_dataset_coordinates`,
:func:`xarray.conventions.cf_encoder`) and creates each variable with the same arguments
xarray's netCDF4 store gives it, so the file is the one ``to_netcdf(engine="netcdf4")``
writes: every attribute, type, storage layout and value alike (``tests/ekflow/test_netcdf_direct.py``,
and for a run file of every scene ``tests/ekflow/test_cf_compliance.py``). :func:`writes_directly` says which datasets it takes: variables in
memory (no dask), of numbers or text, whose encodings ask for nothing but their coordinates
and fill value; any other dataset goes to xarray's writer.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

#: whether numeric variables go through netCDF4's one-call ``Variable._put`` (:func:`_put_numbers`)
RAW_PUT = True

#: Encoding keys :func:`write_netcdf4` honours; a variable asking for any other (compression,
#: chunking, scaling, a stored dtype) is written by xarray.
DIRECT_ENCODING = frozenset({"coordinates", "_FillValue"})

# createVariable's arguments for a variable without storage encodings, as xarray's netCDF4
# store passes them (xarray.backends.netCDF4_.NetCDF4DataStore.prepare_variable)
_STORAGE = dict(zlib=False, complevel=4, shuffle=True, fletcher32=False, contiguous=False, chunksizes=None, endian="native", least_significant_digit=None)


def writes_directly(dataset: xr.Dataset, encoding: Mapping[str, Mapping[str, Any]]) -> bool:
    """Whether :func:`write_netcdf4` writes ``dataset`` with ``encoding`` as xarray would.

    Parameters
    ----------
    dataset
        The dataset to write.
    encoding
        Per-variable encodings as :meth:`xarray.Dataset.to_netcdf` takes them; they replace
        the variable's own.
    """
    for name, variable in dataset.variables.items():
        wanted = encoding.get(str(name), variable.encoding)
        if not set(wanted) <= DIRECT_ENCODING or variable.chunks is not None:
            return False
        kind = variable.dtype.kind
        if kind not in "biufUO" or (kind == "O" and not all(isinstance(item, str) for item in np.ravel(variable.values))):
            return False
    return True


def write_netcdf4(dataset: xr.Dataset, path: Path | str, encoding: Mapping[str, Mapping[str, Any]]) -> None:
    """Write ``dataset`` as netCDF-4 to ``path`` (replacing it), as ``to_netcdf(path, engine="netcdf4", encoding=encoding)``.

    Only for datasets :func:`writes_directly` accepts.

    Raises
    ------
    RuntimeError
        The netCDF library's error, as xarray's writer raises it (a full disk: "NetCDF: HDF error").
    """
    import netCDF4
    from xarray import conventions  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    variables, attributes = conventions.encode_dataset_coordinates(dataset)
    for name, wanted in encoding.items():
        variables[name].encoding = dict(wanted)
    variables, attributes = conventions.cf_encoder(variables, attributes)
    with netCDF4.Dataset(path, mode="w", clobber=True, format="NETCDF4") as store:
        for key, value in attributes.items():
            _set_global_attribute(store, key, value)
        for variable in variables.values():
            for dim, size in zip(variable.dims, variable.shape):
                if dim not in store.dimensions:
                    store.createDimension(dim, size)
        for name, variable in variables.items():
            attrs = dict(variable.attrs)
            fill_value = attrs.pop("_FillValue", None)
            text = variable.dtype.kind in "UO"
            created = store.createVariable(
                name, str if text else variable.dtype, variable.dims, fill_value=fill_value, **_STORAGE
            )
            created.setncatts(attrs)
            created.set_auto_maskandscale(False)
            created.set_auto_chartostring(False)
            if text:
                created[...] = np.asarray(variable.values, dtype=object)
            else:
                _put_numbers(created, variable.values)


def _put_numbers(created: Any, values: np.ndarray) -> None:
    """Write a whole numeric variable in one library call.

    ``Variable.__setitem__`` turns ``[...]`` into start, count and stride in Python on every
    write, a third of a run file's write time (15.3 against 10.2 ms for a Taylor–Green nx 16
    run file, ``python benchmarks/campaign_overhead.py --run-file``). ``Variable._put`` takes them as they are: netCDF4's
    own private method behind ``__setitem__``, kept since netCDF4 1.0; without it (or for an
    empty variable) the public path writes.
    """
    array = np.ascontiguousarray(values, dtype=created.dtype)
    if not RAW_PUT or array.size == 0 or not hasattr(created, "_put"):
        created[...] = array
        return
    rank = array.ndim
    created._put(array, np.zeros(rank, np.intp), np.array(array.shape, np.intp), np.ones(rank, np.intp))


def _set_global_attribute(store: Any, key: str, value: Any) -> None:
    """As xarray's netCDF4 store: a list of several strings as NC_STRING, anything else as netCDF4 writes it."""
    array = np.asarray(value)
    if array.dtype.kind in "US" and array.size > 1:
        store.setncattr_string(key, value)
    else:
        store.setncattr(key, value)
