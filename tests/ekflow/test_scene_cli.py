"""``ekflow scenes`` and ``ekflow scene``: output, files and exit codes."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import ekflow.scenes.scene as scene_module
from ekflow.cli import main
from ekflow.scenes import Parameter, Scene, SceneResult, shared_parameters
from solver.registry import Registry


class Relaxation(Scene):
    """Forward Euler on du/dt = -u/Re over a line of particles; diverges when dt > 2 Re."""

    name = "relaxation"
    description = "velocity relaxing to rest"
    reference = "exact: u = exp(-t / Re)"
    parameters = shared_parameters(nx=5, Re=(1.0, 0.01, 100.0), t_end=1.0) + (
        Parameter("shape", str, "uniform", "initial profile", choices=("uniform", "sine")),
    )

    def run(self, parameters, progress=None):
        re, t_end = parameters["Re"], parameters["t_end"]
        dt = parameters["dt"] or 0.1 * re
        n_steps = math.ceil(t_end / dt - 1e-12)
        x = np.linspace(0.0, 1.0, parameters["nx"])
        u = np.ones_like(x) if parameters["shape"] == "uniform" else np.sin(np.pi * x)
        initial = u.copy()
        for step in range(1, n_steps + 1):
            u = u - dt * u / re
            if progress is not None:
                progress(step / n_steps)
            if np.abs(u).max() > 1e8:
                return SceneResult({}, {"n_steps": step}, status="diverged", reason="velocity above 1e8", failed_step=step)
        exact = initial * math.exp(-n_steps * dt / re)
        error = float(np.abs(u - exact).max() / np.abs(initial).max())
        fields = {"x": x, "y": np.zeros_like(x), "u": u, "v": np.zeros_like(x), "kind": np.zeros(x.size, np.int8)}
        return SceneResult(fields, {"n_steps": n_steps, "t_final": n_steps * dt, "max_error": error})


class Crashing(Scene):
    name = "crashing"
    description = "raises inside the numerics"
    parameters = shared_parameters(omit=("scheme",))

    def run(self, parameters, progress=None):
        if progress is not None:
            progress(0.5)
        raise RuntimeError("GMRES did not converge\nafter 500 iterations")


@pytest.fixture(autouse=True)
def scenes(monkeypatch) -> Registry:
    registry: Registry[Scene] = Registry("scene")
    monkeypatch.setattr(scene_module, "SCENES", registry)
    registry.add("relaxation", Relaxation())
    registry.add("crashing", Crashing())
    return registry


def one_line(text: str) -> str:
    assert text.count("\n") == 1 and text.endswith("\n"), text
    return text.rstrip("\n")


def test_scenes_lists_every_scene_its_reference_and_parameters(capsys) -> None:
    assert main(["scenes"]) == 0
    out = capsys.readouterr().out
    assert "relaxation: velocity relaxing to rest\n  reference: exact: u = exp(-t / Re)\n" in out
    assert "crashing: raises inside the numerics\n  reference: none\n" in out
    for scene in (Relaxation(), Crashing()):
        for parameter in scene.parameters:
            assert f"  {parameter.describe()}; {parameter.description}\n" in out
    assert "  Re: float, default 1, range [0.01, 100]; Reynolds number U L / nu\n" in out
    assert "  shape: str, default uniform, one of uniform, sine; initial profile\n" in out


def test_an_ok_run_writes_its_file_and_a_one_line_summary(tmp_path: Path, capsys) -> None:
    out = tmp_path / "runs" / "relaxation.nc"
    assert main(["scene", "relaxation", "--set", "nx=7", "--set", "Re=2", "--set", "shape=sine", "--out", str(out)]) == 0
    captured = capsys.readouterr()
    assert captured.err == ""  # no progress bar off a terminal
    summary = one_line(captured.out)
    assert summary.startswith("relaxation: ok in ")
    assert "n_steps=5 t_final=1 max_error=" in summary and summary.endswith(f"wrote {out}")
    with xr.open_dataset(out) as dataset:
        assert dataset.attrs["status"] == "ok" and dataset.sizes["particle"] == 7
        parameters = json.loads(dataset.attrs["parameters"])
        assert parameters["nx"] == 7 and parameters["Re"] == 2.0 and parameters["dt"] is None
        assert "ekflow scene relaxation --set nx=7 --set Re=2 --set shape=sine --out" in dataset.attrs["history"]
        # forward Euler, dt = 0.2, 5 steps: (1 - 0.1)^5 against exp(-0.5)
        assert float(dataset["max_error"]) == pytest.approx(abs(0.9**5 - math.exp(-0.5)), rel=1e-9)
    assert [path.name for path in out.parent.iterdir()] == ["relaxation.nc"]  # no temporary left


def test_a_diverged_run_exits_3_and_still_writes_its_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "diverged.nc"
    assert main(["scene", "relaxation", "--set", "dt=5", "--set", "t_end=200", "--out", str(out)]) == 3
    captured = capsys.readouterr()
    assert one_line(captured.out).startswith("relaxation: diverged at step 14 in ")
    assert one_line(captured.err) == "ekflow: scene relaxation diverged at step 14: velocity above 1e8"
    with xr.open_dataset(out) as dataset:
        assert dataset.attrs["status"] == "diverged" and int(dataset.attrs["failed_step"]) == 14


def test_a_failed_run_exits_1_prints_the_reason_in_one_line_and_writes_its_file(tmp_path: Path, capsys) -> None:
    out = tmp_path / "failed.nc"
    assert main(["scene", "crashing", "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert one_line(captured.out).startswith("crashing: failed in ")
    assert one_line(captured.err) == "ekflow: scene crashing failed: RuntimeError: GMRES did not converge after 500 iterations"
    assert "Traceback" not in captured.err
    with xr.open_dataset(out) as dataset:
        assert dataset.attrs["status"] == "failed"
        assert dataset.attrs["reason"] == "RuntimeError: GMRES did not converge after 500 iterations"


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["scene", "nope"], "unknown scene 'nope'; allowed: relaxation, crashing"),
        (["scene", "relaxation", "--set", "foo=1"], "unknown parameter 'foo' for scene 'relaxation'; allowed: nx, Re, scheme, operators, frame, kernel, dt, t_end, steady_tol, shape"),
        (["scene", "relaxation", "--set", "nx=2.5"], "parameter 'nx' = '2.5' is not an integer; allowed: int >= 4"),
        (["scene", "relaxation", "--set", "Re=0"], "parameter 'Re' = 0 is out of range; allowed: float [0.01, 100]"),
        (["scene", "relaxation", "--set", "Re=inf"], "parameter 'Re' = 'inf' is not finite"),
        (["scene", "relaxation", "--set", "scheme=rk4"], "parameter 'scheme' = 'rk4' is not allowed; allowed: explicit, implicit1, implicit2"),
        (["scene", "relaxation", "--set", "kernel=gauss"], "allowed: wendland_c2, cubic_spline, quintic_spline"),
        (["scene", "relaxation", "--set", "nx"], "--set: 'nx' is not key=value"),
        (["scene", "relaxation", "--set", "nx=8", "--set", "nx=9"], "--set: parameter 'nx' is given twice"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_writes_nothing(tmp_path: Path, capsys, arguments, message) -> None:
    out = tmp_path / "never" / "run.nc"
    assert main([*arguments, "--out", str(out)]) == 2
    captured = capsys.readouterr()
    error = one_line(captured.err)
    assert error.startswith("ekflow: error: ") and message in error
    assert captured.out == ""
    assert not out.parent.exists()


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (["scene", "relaxation", "--out", "OUT/run.txt"], "--out: 'OUT/run.txt' is not allowed; it must be a file name ending in .nc"),
        (["scene"], "the following arguments are required: NAME"),
        (["scenery"], "unknown command 'scenery' (did you mean 'scene'?); allowed: study, scenes, scene"),
        (["scene", "relaxaton"], "unknown scene 'relaxaton' (did you mean 'relaxation'?)"),
        (["scenes", "relaxaton"], "unknown scene 'relaxaton' (did you mean 'relaxation'?)"),
    ],
)
def test_usage_errors_are_one_line_exit_2(tmp_path: Path, capsys, arguments, message) -> None:
    arguments = [argument.replace("OUT", str(tmp_path / "never")) for argument in arguments]
    message = message.replace("OUT", str(tmp_path / "never"))
    assert main(arguments) == 2
    error = one_line(capsys.readouterr().err)
    assert error.startswith("ekflow: error: ") and message in error
    assert not (tmp_path / "never").exists()


def test_scene_writes_name_nc_here_without_out(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    assert main(["scene", "relaxation"]) == 0
    assert "wrote relaxation.nc" in capsys.readouterr().out and (tmp_path / "relaxation.nc").is_file()


def test_scenes_name_describes_that_scene_only(capsys) -> None:
    assert main(["scenes", "relaxation"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("relaxation: ") and not any(line and not line.startswith((" ", "relaxation")) for line in lines)


def test_derived_parameters_accept_auto(tmp_path: Path, capsys) -> None:
    out = tmp_path / "auto.nc"
    assert main(["scene", "relaxation", "--set", "dt=auto", "--set", "steady_tol=none", "--out", str(out)]) == 0
    with xr.open_dataset(out) as dataset:
        parameters = json.loads(dataset.attrs["parameters"])
        assert parameters["dt"] is None and parameters["steady_tol"] is None
