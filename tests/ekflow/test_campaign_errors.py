"""Failures outside the campaign file: one line on stderr and a documented exit code, never a traceback."""

from __future__ import annotations

import errno
import io
import subprocess
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import ekflow.storage as storage
from ekflow.campaigns import load_campaign, run_campaign
from ekflow.cli import main

BASE = "name: e\nscene: taylor_green\nparameters: {nx: 8, t_end: 0.01}\nsweep: {grid: {Re: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]}}\n"


def _one_line(error: str) -> None:
    assert error.count("\n") == 1 and "Traceback" not in error, error


def test_collect_on_a_read_only_folder_is_one_line(client, tmp_path: Path, capsys, monkeypatch) -> None:
    path = tmp_path / "e.yaml"
    path.write_text(BASE + f"output: {tmp_path / 'e'}\n")
    run_campaign(load_campaign(path), client=client, stream=io.StringIO())
    capsys.readouterr()

    def read_only(*arguments, **options):
        raise OSError(errno.EROFS, "Read-only file system", str(tmp_path / "e" / ".campaign.nc.x.tmp"))

    monkeypatch.setattr(storage.tempfile, "mkstemp", read_only)
    assert main(["collect", str(tmp_path / "e")]) == 1
    error = capsys.readouterr().err
    _one_line(error)
    assert "cannot write" in error and "Read-only file system" in error


@pytest.mark.parametrize("writer", ["direct", "xarray"])
def test_a_netcdf_error_on_a_full_disk_is_an_os_error(writer: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import ekflow.netcdf_direct

    def hdf_error(*arguments, **options):
        raise RuntimeError("NetCDF: HDF error")

    class Full:
        f_bavail = 0

    monkeypatch.setattr(xr.Dataset, "to_netcdf", hdf_error)
    monkeypatch.setattr(ekflow.netcdf_direct, "write_netcdf4", hdf_error)
    monkeypatch.setattr(storage.os, "statvfs", lambda path: Full())
    dataset = xr.Dataset({"a": ("n", np.arange(3.0))})
    if writer == "xarray":
        dataset["a"].encoding["zlib"] = True  # not one the direct writer takes
    with pytest.raises(OSError) as raised:
        storage.write_netcdf_atomically(dataset, tmp_path / "a.nc")
    assert raised.value.errno == errno.ENOSPC and raised.value.filename == str(tmp_path / "a.nc")
    assert list(tmp_path.iterdir()) == []


@pytest.fixture
def small_disk(tmp_path: Path):
    """A 160 KB tmpfs (room for a few run files), or skip where mounting is not allowed."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=160k", "tmpfs", str(mount)], capture_output=True).returncode:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    try:
        yield mount
    finally:
        subprocess.run(["umount", "-l", str(mount)], capture_output=True)


def test_a_full_disk_is_one_line_and_a_rerun_loses_and_recomputes_nothing(
    small_disk: Path, tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    path = tmp_path / "e.yaml"
    path.write_text(BASE + "cluster: {workers: 1}\nretries: 0\n")
    assert main(["run", str(path), "--output", str(small_disk / "e")]) == 1
    error = capsys.readouterr().err
    _one_line(error)
    assert "No space left on device" in error and "resumes" in error
    before = {item.name: item.stat().st_ino for item in (small_disk / "e" / "runs").glob("*.nc")}
    assert 1 <= len(before) < 6
    subprocess.run(["mount", "-o", "remount,size=50m", str(small_disk)], check=True)
    assert main(["run", str(path), "--output", str(small_disk / "e")]) == 0
    after = {item.name: item.stat().st_ino for item in (small_disk / "e" / "runs").glob("*.nc")}
    assert len(after) == 6 and {name: after[name] for name in before} == before
    with xr.open_dataset(small_disk / "e" / "campaign.nc") as collected:
        assert list(collected["status"].values) == ["ok"] * 6


def test_a_cluster_that_fails_to_start_is_one_line(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    import ekflow.campaigns.clusters as clusters

    def no_port(*arguments, **options):
        raise OSError(errno.EADDRINUSE, "Address already in use")

    monkeypatch.setattr(clusters, "local_cluster", no_port)
    path = tmp_path / "e.yaml"
    path.write_text(BASE + f"output: {tmp_path / 'e'}\n")
    assert main(["run", str(path)]) == 1
    error = capsys.readouterr().err
    _one_line(error)
    assert error.startswith("ekflow: error: cluster: cannot start or reach it: OSError: [Errno 98] Address already in use")


def test_ctrl_c_in_scene_is_one_line(tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch) -> None:
    import ekflow.scenes.scene as framework

    def interrupted(*arguments, **options):
        raise KeyboardInterrupt

    monkeypatch.setattr(framework, "run_scene", interrupted)
    assert main(["scene", "taylor_green", "--out", str(tmp_path / "x.nc")]) == 130
    error = capsys.readouterr().err
    _one_line(error)
    assert "interrupted" in error and not (tmp_path / "x.nc").exists()


@pytest.mark.parametrize("out", ["/proc/ekflow-test.nc", "FILE/run.nc"], ids=["read-only-place", "below-a-file"])
def test_an_unwritable_scene_out_is_refused_before_the_run(
    tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch, out: str
) -> None:
    import ekflow.scenes.scene as framework

    monkeypatch.setattr(framework, "run_scene", lambda *a, **k: pytest.fail("the scene ran before --out was checked"))
    (tmp_path / "FILE").write_text("a file, not a folder")
    out = out.replace("FILE", str(tmp_path / "FILE"))
    assert main(["scene", "taylor_green", "--out", out]) == 2
    error = capsys.readouterr().err
    _one_line(error)
    assert error.startswith("ekflow: error: --out: cannot write in ")
