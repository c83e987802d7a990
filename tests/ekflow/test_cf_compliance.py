"""Run files of every scene and a campaign's campaign.nc pass the IOOS compliance-checker (cf:1.11)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import ekflow
from cf_compliance import cf_errors
from netcdf_layout import netcdf_layout
from ekflow.campaigns import load_campaign, run_campaign
from ekflow.scenes import SCENES, run_scene
from ekflow.storage import coordinates_without_fill, write_netcdf_atomically

# The smallest run of each scene that still has every kind of variable it writes.
SMALL = {
    "taylor_green": {"nx": 16, "t_end": 0.05, "frame": "lagrangian", "output_every": 0.025},
    "poiseuille": {"nx": 8, "t_end": 0.002, "frame": "lagrangian", "output_every": 0.001},
    "lid_driven_cavity": {"nx": 12, "t_end": 0.2},
    "cylinder_lattice": {"nx": 16, "t_end": 0.05},
    "gouy_chapman": {"nx": 20},
    "eof_channel": {"nx": 8, "t_end": 0.5},
    "ek_corners": {"nx": 16, "method": "march", "t_end": 0.02, "output_every": 0.01},
    "li_air_pore": {"nx": 16, "method": "march", "t_end": 0.02, "output_every": 0.01},
    "sphere_lattice": {"nx": 8, "method": "march", "t_end": 0.05},
    "porous_image": {"method": "march", "t_end": 0.05},
    "random_electrode": {"size": 16, "porosity": 0.6, "grain_radius": 0.15, "method": "march", "t_end": 0.05},
    "slit_dispersion": {"nx": 8},
    "li_air_discharge": {"size": 16, "t_end": 40.0, "output_every": 10.0},
}


def test_every_scene_has_a_small_case() -> None:
    assert sorted(SMALL) == sorted(SCENES.names())


@pytest.mark.parametrize("name", sorted(SMALL))
def test_a_run_file_of_every_scene_is_cf_compliant(name: str, tmp_path: Path) -> None:
    dataset, result = run_scene(name, SMALL[name])
    assert result.status in ("ok", "clogged"), result.reason
    path = write_netcdf_atomically(dataset, tmp_path / f"{name}.nc")
    assert cf_errors(path) == []
    # the run file is written directly through netCDF4 (ekflow.netcdf_direct): the file xarray writes
    dataset.to_netcdf(tmp_path / "xarray.nc", engine="netcdf4", encoding=coordinates_without_fill(dataset))
    assert netcdf_layout(path) == netcdf_layout(tmp_path / "xarray.nc")
    with xr.open_dataset(path) as stored:
        # positions are the particles' coordinates, the versions are in the file itself
        assert {"x", "y"} <= set(stored.coords) and stored["x"].dims == ("particle",)
        assert "numpy" in stored.attrs["package_versions"] and stored.attrs["Conventions"] == "CF-1.11"
        assert "_FillValue" not in stored["x"].encoding
        if "t" in stored.dims:
            assert stored["t"].attrs["reference_scale"] == "L/U" and "time" not in stored.dims


def test_the_checker_finds_what_cf_forbids(tmp_path: Path) -> None:
    """The helper is not blind: a coordinate with a _FillValue and flags without values are errors."""
    bad = xr.Dataset(
        {"status": ("g", np.array([0, 1], np.int8), {"long_name": "s", "flag_meanings": "a b"})},
        coords={"g": ("g", np.array([0.0, 1.0]), {"long_name": "g", "units": "1"})},
        attrs={"Conventions": "CF-1.11"},
    )
    bad.to_netcdf(tmp_path / "bad.nc")  # xarray gives the float coordinate a _FillValue
    errors = cf_errors(tmp_path / "bad.nc")
    assert any("_FillValue" in error for error in errors) and any("flag_values" in error for error in errors)


def test_campaign_nc_is_cf_compliant(client, tmp_path: Path) -> None:
    spec = tmp_path / "c.yaml"
    spec.write_text(
        "name: cf\nscene: ek_corners\nparameters: {method: march, t_end: 0.01}\n"
        "sweep:\n  grid: {zeta: [0, -1], scheme: [implicit1, implicit2]}\n  zip: {nx: [16, 20], dt: [0.005, 0.0025]}\n"
        f"output: {tmp_path / 'out'}\n"
    )
    outcome = run_campaign(load_campaign(spec), client=client, stream=io.StringIO())
    assert outcome.exit_code() == 0
    assert cf_errors(tmp_path / "out" / "campaign.nc") == []
    collected = ekflow.open_campaign(tmp_path / "out")
    assert collected["run"].attrs["long_name"] and collected["zeta"].attrs["units"] == "1"
    assert collected["status_flag"].attrs["flag_meanings"].split()[collected["status_flag"].values.flat[0]] == "ok"
    # dt is swept and every run's dt diagnostic is that dt: the coordinate holds it, no dt_diagnostic
    assert "dt_diagnostic" not in collected and list(collected["dt"].values) == [0.005, 0.0025]
