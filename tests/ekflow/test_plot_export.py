"""``ekflow plot`` and ``ekflow export --vtk``: a run's particles as a figure and as VTK for ParaView."""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree
from pathlib import Path

import matplotlib.image
import meshio
import numpy as np
import pytest
import xarray as xr

from ekflow.cli import main
from ekflow.scenes import run_scene
from ekflow.storage import write_netcdf_atomically
from ekflow.visual.fields import colour_map, run_title


@pytest.fixture(scope="module")
def corners(tmp_path_factory) -> Path:
    """An ek_corners run with a double layer (psi < 0 everywhere) and a flow."""
    dataset, result = run_scene("ek_corners", {"nx": 16, "method": "march", "t_end": 0.05, "zeta": -2.0})
    assert result.status == "ok"
    return write_netcdf_atomically(dataset, tmp_path_factory.mktemp("plot") / "corners.nc")


@pytest.fixture(scope="module")
def discharge(tmp_path_factory) -> Path:
    """A small discharge with snapshots."""
    dataset, result = run_scene("li_air_discharge", {"size": 16, "t_end": 40.0, "output_every": 10.0})
    return write_netcdf_atomically(dataset, tmp_path_factory.mktemp("plot") / "discharge.nc")


def test_plot_writes_a_figure_of_the_fields(corners: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "fields.png"
    assert main(["plot", str(corners), "--field", "speed,psi,p", "--out", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    image = matplotlib.image.imread(out)
    assert image.shape[1] > 2.5 * image.shape[0] * 0.9  # three panels side by side
    assert np.std(image[..., :3]) > 0.05  # not a blank page
    # default: beside the run file, speed and psi
    assert main(["plot", str(corners)]) == 0 and corners.with_suffix(".png").is_file()


def test_one_signed_fields_get_a_sequential_map_two_signed_a_diverging_one() -> None:
    assert colour_map(np.array([-3.0, -1.0, -0.1]))[0] == "viridis_r"
    assert colour_map(np.array([0.0, 1.0, 2.0]))[0] == "viridis"
    cmap, norm = colour_map(np.array([-1.0, 2.0]))
    assert cmap == "RdBu_r" and norm.vcenter == 0.0


def test_the_title_names_the_run(corners: Path) -> None:
    with xr.open_dataset(corners) as dataset:
        title = run_title(dataset, corners)
    assert title.startswith("ek_corners, corners.nc: ok") and "nx=16" in title and "zeta=-2" in title


def test_plot_errors_are_one_line(corners: Path, tmp_path: Path, capsys) -> None:
    assert main(["plot", str(corners), "--field", "psii"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "'psii' is not a field of this run; allowed: u, v, p" in error
    assert main(["plot", str(tmp_path / "none.nc")]) == 2
    assert "is not a file" in capsys.readouterr().err
    assert main(["plot", str(corners), "--snapshot", "0"]) == 2
    assert "the run has no snapshots" in capsys.readouterr().err


def test_plot_a_snapshot(discharge: Path, tmp_path: Path) -> None:
    assert main(["plot", str(discharge), "--snapshot", "-1", "--field", "c,label", "--out", str(tmp_path / "s.png")]) == 0
    assert (tmp_path / "s.png").stat().st_size > 10_000


def test_export_vtk_has_every_field_and_the_velocity(corners: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "corners.vtu"
    assert main(["export", str(corners), "--vtk", "--out", str(out)]) == 0
    mesh = meshio.read(out)
    with xr.open_dataset(corners) as dataset:
        assert mesh.points.shape == (dataset.sizes["particle"], 3)
        np.testing.assert_allclose(mesh.points[:, 0], dataset["x"].values)
        np.testing.assert_allclose(mesh.point_data["psi"], dataset["psi"].values)
        np.testing.assert_allclose(mesh.point_data["velocity"][:, 1], dataset["v"].values)
        assert set(mesh.point_data["kind"]) <= {0, 1, 2} and mesh.cells[0].type == "vertex"
    assert main(["export", str(corners)]) == 2
    assert "give a format; allowed: --vtk" in capsys.readouterr().err


def test_export_snapshots_as_a_paraview_time_series(discharge: Path, tmp_path: Path) -> None:
    out = tmp_path / "d.vtu"
    assert main(["export", str(discharge), "--vtk", "--out", str(out)]) == 0
    collection = ElementTree.parse(tmp_path / "d_snapshots.pvd").getroot()
    entries = collection.findall("./Collection/DataSet")
    with xr.open_dataset(discharge) as dataset:
        times = dataset["snapshot_time"].values
        assert [float(entry.get("timestep")) for entry in entries] == list(times)
        last = meshio.read(tmp_path / entries[-1].get("file"))
        np.testing.assert_allclose(last.point_data["c"], dataset["snapshot_c"].values[-1])


def test_a_marched_run_keeps_snapshots_on_its_way_to_steady_state(tmp_path: Path) -> None:
    dataset, result = run_scene("ek_corners", {"nx": 16, "method": "march", "t_end": 0.1, "output_every": 0.025})
    assert result.status == "ok"
    times = dataset["snapshot_time"].values
    assert times[0] == 0.0 and times[-1] == pytest.approx(0.1) and np.all(np.diff(times) > 0) and len(times) == 5
    np.testing.assert_allclose(dataset["snapshot_u"].values[-1], dataset["u"].values)  # the last one is the final state
    assert dataset["snapshot_speed"].values[0].max() == 0.0  # from rest
    speed = dataset["mean_speed"].values
    assert dataset["mean_speed"].dims == ("t",) and speed[0] == 0.0 and abs(speed[-1] - speed[-2]) < 0.1 * speed[-1]
    path = write_netcdf_atomically(dataset, tmp_path / "marched.nc")
    assert main(["plot", str(path), "--snapshot", "1", "--field", "speed,v", "--out", str(tmp_path / "s1.png")]) == 0
    steady, _ = run_scene("ek_corners", {"nx": 16, "output_every": 0.025})  # a steady solve has no time to record
    assert "snapshot" not in steady.dims


#: Every scene whose time march records snapshots, at small settings: (overrides, output_every).
MARCHED = {
    "ek_corners": ({"nx": 16, "method": "march", "t_end": 0.1}, 0.025),
    "li_air_pore": ({"nx": 16, "method": "march", "t_end": 0.1}, 0.025),
    "lid_driven_cavity": ({"nx": 16, "t_end": 0.2}, 0.05),
    "cylinder_lattice": ({"nx": 16, "method": "march", "t_end": 0.2}, 0.05),
    "sphere_lattice": ({"nx": 12, "method": "march", "t_end": 0.2}, 0.05),
    "eof_channel": ({"nx": 8, "t_end": 2.0, "dt": 0.1}, 0.5),
}


@pytest.mark.parametrize("name", sorted(MARCHED))
def test_every_marching_flow_scene_keeps_snapshots_from_rest_to_its_final_state(name: str) -> None:
    overrides, every = MARCHED[name]
    dataset, result = run_scene(name, {**overrides, "output_every": every})
    assert result.status == "ok", result.reason
    times = dataset["snapshot_time"].values
    assert times[0] == 0.0 and np.all(np.diff(times) > 0) and len(times) >= 4
    assert dataset["snapshot_speed"].dims == ("snapshot", "particle")
    np.testing.assert_allclose(dataset["snapshot_u"].values[-1], dataset["u"].values)  # the last one is the final state
    fluid = dataset["kind"].values == 0
    assert np.all(dataset["snapshot_speed"].values[0][fluid] == 0.0)  # from rest
    assert dataset["mean_speed"].dims == ("t",) and dataset["mean_speed"].values[-1] > 0.0
