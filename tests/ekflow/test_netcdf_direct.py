"""The direct netCDF-4 writer gives the file xarray's writer gives (ekflow.netcdf_direct).

Reference: xarray's own ``Dataset.to_netcdf(engine="netcdf4")``; the files are compared in
every attribute, dimension, variable type, storage layout and value (``netcdf_layout``). The
cf_compliance test compares them for a run file of every scene.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
from netcdf_layout import netcdf_layout

from ekflow import netcdf_direct
from ekflow.netcdf_direct import write_netcdf4, writes_directly
from ekflow.storage import coordinates_without_fill, write_netcdf_atomically


def _sample() -> xr.Dataset:
    """Every kind of variable a run file has: coordinates, per-particle fields, a time series, flags, scalars, text."""
    particle = np.arange(5)
    dataset = xr.Dataset(
        {
            "u": ("particle", np.linspace(-1.0, 1.0, 5), {"units": "U", "standard_name": "x_velocity"}),
            "kind": ("particle", np.array([0, 1, 0, 2, 0], np.int8), {"flag_values": np.array([0, 1, 2], np.int8), "flag_meanings": "fluid wall solid"}),
            "speed": ("t", np.array([1.0, 0.5, math.nan]), {"long_name": "largest speed"}),
            "converged": ((), True),
            "n_steps": ((), np.int64(12)),
            "error": ((), 1.5e-3, {"units": "1"}),
            "label": ("t", np.array(["a", "bé", "c"], dtype=object)),
        },
        coords={"x": ("particle", particle * 0.1, {"units": "L"}), "t": ("t", np.array([0.0, 0.5, 1.0]), {"units": "L/U"})},
        attrs={"Conventions": "CF-1.11", "parameters": '{"nx": 16}', "several": ["one", "two"], "count": np.int32(3), "scale": 0.25},
    )
    dataset["u"].encoding["coordinates"] = "x"
    return dataset


@pytest.fixture(params=[True, False], ids=["raw-put", "public-setitem"])
def numeric_path(request, monkeypatch):
    """Both ways numbers reach the library: netCDF4's one-call ``_put`` and its public ``[...]``."""
    monkeypatch.setattr(netcdf_direct, "RAW_PUT", request.param)
    return request.param


def test_the_direct_file_is_the_one_xarray_writes(tmp_path: Path, numeric_path: bool) -> None:
    dataset = _sample()
    encoding = coordinates_without_fill(dataset)
    assert writes_directly(dataset, encoding)
    write_netcdf4(dataset, tmp_path / "direct.nc", encoding)
    dataset.to_netcdf(tmp_path / "xarray.nc", engine="netcdf4", encoding=encoding)
    direct, reference = netcdf_layout(tmp_path / "direct.nc"), netcdf_layout(tmp_path / "xarray.nc")
    assert direct == reference
    with xr.open_dataset(tmp_path / "direct.nc") as back:
        xr.testing.assert_identical(back.load(), xr.open_dataset(tmp_path / "xarray.nc").load())
        assert back["converged"].dtype == bool and back["label"].values.tolist() == ["a", "bé", "c"]


def test_without_encodings_too(tmp_path: Path, numeric_path: bool) -> None:
    dataset = _sample()
    write_netcdf4(dataset, tmp_path / "direct.nc", {})
    dataset.to_netcdf(tmp_path / "xarray.nc", engine="netcdf4")
    assert netcdf_layout(tmp_path / "direct.nc") == netcdf_layout(tmp_path / "xarray.nc")


def test_empty_and_multidimensional_variables(tmp_path: Path, numeric_path: bool) -> None:
    dataset = _sample().assign(
        none=("empty", np.zeros(0)),
        grid=(("row", "col"), np.arange(12, dtype=np.int32).reshape(3, 4)),
        strided=(("col",), np.arange(8.0)[::2]),
    )
    write_netcdf4(dataset, tmp_path / "direct.nc", {})
    dataset.to_netcdf(tmp_path / "xarray.nc", engine="netcdf4")
    assert netcdf_layout(tmp_path / "direct.nc") == netcdf_layout(tmp_path / "xarray.nc")
    with xr.open_dataset(tmp_path / "direct.nc") as back:
        np.testing.assert_array_equal(back["grid"].values, dataset["grid"].values)
        np.testing.assert_array_equal(back["strided"].values, [0.0, 2.0, 4.0, 6.0])
        assert back["none"].size == 0


@pytest.mark.parametrize(
    "change",
    [
        lambda d: d["u"].encoding.update(zlib=True),  # compression
        lambda d: d["u"].encoding.update(dtype="float32"),  # a stored type
        lambda d: d.assign(raw=("n", np.array([b"ab", b"c"]))),  # bytes become a character dimension
        lambda d: d.assign(when=("n", np.array(["2026-01-01", "2026-01-02"], dtype="datetime64[ns]"))),
        lambda d: d.drop_vars("label").chunk(),  # dask-backed
    ],
    ids=["compressed", "stored-dtype", "bytes", "datetime", "dask"],
)
def test_what_it_does_not_take_goes_to_xarray(change, tmp_path: Path) -> None:
    dataset = _sample()
    changed = change(dataset)
    dataset = dataset if changed is None else changed
    assert not writes_directly(dataset, {})
    path = write_netcdf_atomically(dataset, tmp_path / "run.nc")  # still written, by xarray
    with xr.open_dataset(path) as back:
        assert set(back.data_vars) == set(dataset.data_vars)


@pytest.mark.parametrize(
    "extra", [np.array([1 + 2j, 3j]), np.array(["a", 1], dtype=object)], ids=["complex", "mixed-objects"]
)
def test_what_netcdf4_cannot_store_is_left_to_xarray_to_refuse(extra, tmp_path: Path) -> None:
    dataset = _sample().assign(extra=("n", extra))
    assert not writes_directly(dataset, {})
    with pytest.raises(ValueError):
        write_netcdf_atomically(dataset, tmp_path / "run.nc")
    assert list(tmp_path.iterdir()) == []
