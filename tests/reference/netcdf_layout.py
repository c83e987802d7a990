"""Everything a netCDF-4 file says, read through the netCDF4 library, for comparing two files' content and metadata."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np


def _comparable(value: Any) -> tuple[str, Any]:
    """A value's type and content, numbers by their bytes (so that NaN equals NaN)."""
    array = np.asarray(value)
    if array.dtype.kind in "OUS":
        return "text", array.tolist()
    return array.dtype.str, (array.shape, array.tobytes())


def _attributes(holder: Any) -> list[tuple[str, tuple[str, Any]]]:
    """(name, (stored type, value)) of each attribute, in the file's order."""
    return [(name, _comparable(holder.getncattr(name))) for name in holder.ncattrs()]


def netcdf_layout(path: Path | str) -> dict[str, Any]:
    """The format, global attributes, dimensions and each variable's type, dimensions, storage, attributes and values."""
    import netCDF4

    with netCDF4.Dataset(path) as store:
        store.set_auto_maskandscale(False)
        variables = []
        for name, variable in store.variables.items():
            variable.set_auto_maskandscale(False)
            values = variable[...]
            variables.append(
                {
                    "name": name,
                    "dtype": "str" if variable.dtype is str else np.dtype(variable.dtype).str,
                    "dimensions": variable.dimensions,
                    "chunking": variable.chunking(),
                    "filters": variable.filters(),
                    "endian": variable.endian(),
                    "attributes": _attributes(variable),
                    "values": _comparable(values),
                }
            )
        return {
            "format": store.data_model,
            "attributes": _attributes(store),
            "dimensions": [(name, len(dim), dim.isunlimited()) for name, dim in store.dimensions.items()],
            "variables": variables,
        }
