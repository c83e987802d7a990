"""The scene framework: parameters, scenes, run_scene, the run's dataset and the progress bar."""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

import ekflow.scenes.scene as scene_module
from ekflow.scenes import SCENES, Parameter, ParameterError, Scene, SceneResult, register_scene, run_scene, shared_parameters
from ekflow.scenes.dataset import scene_dataset
from ekflow.scenes.progress import ProgressBar
from ekflow.storage import write_netcdf_atomically
from solver.kernels import KERNELS
from solver.registry import Registry, UnknownNameError

BLOWUP = 1e6


class Decay(Scene):
    """A Taylor–Green-like field whose amplitude obeys dA/dt = -2A/Re, stepped by forward Euler.

    Stable (and first-order accurate against exp(-2t/Re)) for dt < Re; for dt > Re the
    amplitude grows by |1 - 2 dt/Re| per step and the run diverges, as a real scheme would.
    """

    name = "decay"
    description = "analytic decay of a periodic vortex"
    reference = "exact: A = exp(-2 t / Re)"
    parameters = shared_parameters(nx=8, Re=(10.0, 0.1, 1000.0), t_end=2.0, omit=("steady_tol",)) + (
        Parameter("amplitude", float, 1.0, "initial velocity amplitude", minimum=0.0, maximum=10.0),
        Parameter("save_series", bool, True, "store the kinetic energy per step"),
        Parameter("steady_tol", float, None, "unused", minimum=0.0, exclusive_minimum=True, none_means="off"),
    )

    def resolve(self, overrides):
        resolved = super().resolve(overrides)
        if resolved["dt"] is None:
            resolved["dt"] = min(0.05 * resolved["Re"], resolved["t_end"] / 20)
        return resolved

    def run(self, parameters, progress=None):
        nx, re, dt = parameters["nx"], parameters["Re"], parameters["dt"]
        n_steps = math.ceil(parameters["t_end"] / dt - 1e-12)
        amplitude = parameters["amplitude"]
        times, energies = [0.0], [amplitude**2 / 4]
        for step in range(1, n_steps + 1):
            amplitude *= 1.0 - 2.0 * dt / re
            times.append(step * dt)
            energies.append(amplitude**2 / 4)
            if progress is not None:
                progress(step / n_steps)
            if abs(amplitude) > BLOWUP:
                return SceneResult(
                    fields={},
                    diagnostics={"n_steps": step, "t_final": step * dt},
                    status="diverged",
                    reason=f"amplitude {abs(amplitude):.3g} > {BLOWUP:g}\n(dt above the stability limit Re)",
                    failed_step=step,
                )
        coordinates = (np.arange(nx) + 0.5) * 2 * np.pi / nx
        x, y = (grid.ravel() for grid in np.meshgrid(coordinates, coordinates, indexing="ij"))
        t_final = n_steps * dt
        exact = parameters["amplitude"] * math.exp(-2 * t_final / re)
        series = {"time": np.array(times), "kinetic_energy": np.array(energies)} if parameters["save_series"] else {}
        return SceneResult(
            fields={
                "x": x,
                "y": y,
                "u": amplitude * np.sin(x) * np.cos(y),
                "v": -amplitude * np.cos(x) * np.sin(y),
                "p": -(amplitude**2) / 4 * (np.cos(2 * x) + np.cos(2 * y)),
                "volume": np.full(x.size, (2 * np.pi / nx) ** 2),
                "kind": np.zeros(x.size, dtype=np.int8),
                "near_wall": np.zeros(x.size, dtype=bool),
            },
            diagnostics={
                "n_steps": n_steps,
                "t_final": t_final,
                "amplitude_error": abs(amplitude - exact) / exact,
                "converged": True,
            },
            series=series,
            units={"kinetic_energy": "1"},
            long_names={"amplitude_error": "relative error of the amplitude against exp(-2t/Re)"},
        )


class Broken(Scene):
    name = "broken"
    description = "raises inside the numerics"
    parameters = shared_parameters(omit=("scheme", "frame"))

    def run(self, parameters, progress=None):
        raise np.linalg.LinAlgError("matrix is singular\n  at row 3")


class Malformed(Scene):
    name = "malformed"
    description = "returns fields of unequal length"
    parameters = ()

    def run(self, parameters, progress=None):
        return SceneResult(fields={"x": np.zeros(3), "u": np.zeros(4)}, diagnostics={})


@pytest.fixture
def scenes(monkeypatch) -> Registry:
    """A private registry holding only the test scenes, in place of the real one."""
    registry: Registry[Scene] = Registry("scene")
    monkeypatch.setattr(scene_module, "SCENES", registry)
    for scene in (Decay(), Broken(), Malformed()):
        register_scene(scene)
    return registry


# --- parameters --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kind", "given", "expected"),
    [
        (float, "0.5", 0.5),
        (float, 2, 2.0),
        (float, np.float32(0.25), 0.25),
        (int, "50", 50),
        (int, " 1e2 ", 100),
        (int, 50.0, 50),
        (int, np.int64(7), 7),
        (bool, "true", True),
        (bool, "False", False),
        (bool, "0", False),
        (bool, np.True_, True),
        (str, " implicit1 ", "implicit1"),
    ],
)
def test_validate_coerces_to_the_declared_type(kind, given, expected) -> None:
    value = Parameter("q", kind, None, "test").validate(given)
    assert value == expected and type(value) is kind


@pytest.mark.parametrize(
    ("parameter", "given", "message"),
    [
        (Parameter("Re", float, 100.0, "", minimum=0.01, maximum=1e4), "fast", "parameter 'Re' = 'fast' is not a number; allowed: float [0.01, 10000]"),
        (Parameter("nx", int, 50, "", minimum=4), "2.5", "parameter 'nx' = '2.5' is not an integer; allowed: int >= 4"),
        (Parameter("nx", int, 50, "", minimum=4), 2.5, "parameter 'nx' = 2.5 is not an integer; allowed: int >= 4"),
        (Parameter("nx", int, 50, "", minimum=4), 3, "parameter 'nx' = 3 is out of range; allowed: int >= 4"),
        (Parameter("Re", float, 100.0, "", minimum=0.01, maximum=1e4), "2e4", "parameter 'Re' = 20000 is out of range; allowed: float [0.01, 10000]"),
        (Parameter("dt", float, None, "", minimum=0.0, exclusive_minimum=True), 0, "parameter 'dt' = 0 is out of range; allowed: float > 0 or none (derived by the scene)"),
        (Parameter("Re", float, 1.0, ""), "nan", "parameter 'Re' = 'nan' is not finite; allowed: finite float"),
        (Parameter("Re", float, 1.0, ""), math.inf, "parameter 'Re' = inf is not finite"),
        (Parameter("nx", int, 50, ""), "inf", "parameter 'nx' = 'inf' is not finite"),
        (Parameter("nx", int, 50, ""), True, "parameter 'nx' = true is a bool, not int"),
        (Parameter("Re", float, 1.0, ""), np.False_, "parameter 'Re' = false is a bool, not float"),
        (Parameter("scheme", str, "implicit2", "", choices=("explicit", "implicit2")), "rk4", "parameter 'scheme' = 'rk4' is not allowed; allowed: explicit, implicit2"),
        (Parameter("scheme", str, "implicit2", "", choices=("explicit", "implicit2")), 2, "parameter 'scheme' = 2 is not text; allowed: explicit, implicit2"),
        (Parameter("dim", int, 2, "", choices=(2, 3)), "4", "parameter 'dim' = 4 is not allowed; allowed: 2, 3"),
        (Parameter("flag", bool, False, ""), "maybe", "parameter 'flag' = 'maybe' is not a bool; allowed: true, false"),
        (Parameter("flag", bool, False, ""), 1, "parameter 'flag' = 1 is not a bool"),
        (Parameter("nx", int, 50, ""), None, "parameter 'nx' needs a value; allowed: finite int"),
        (Parameter("nx", int, 50, ""), [50], "parameter 'nx' = [50] is not a number"),
        (Parameter("name", str, "a", "", choices=("a",)), "two\nlines", "parameter 'name' = 'two lines' is not allowed; allowed: a"),
    ],
)
def test_validate_refuses_in_one_line_naming_the_parameter(parameter, given, message) -> None:
    with pytest.raises(ParameterError) as caught:
        parameter.validate(given)
    assert message in str(caught.value)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("given", [None, "auto", "None", " null "])
def test_a_none_default_accepts_none_and_auto(given) -> None:
    assert Parameter("dt", float, None, "", minimum=0.0, exclusive_minimum=True).validate(given) is None


@pytest.mark.parametrize(
    ("parameter", "line"),
    [
        (Parameter("Re", float, 100, "", minimum=0.01, maximum=1000), "Re: float, default 100, range [0.01, 1000]"),
        (Parameter("scheme", str, "implicit2", "", choices=("explicit", "implicit1", "implicit2")), "scheme: str, default implicit2, one of explicit, implicit1, implicit2"),
        (Parameter("dt", float, None, "", minimum=0, exclusive_minimum=True, none_means="from the stability limits"), "dt: float, default none (from the stability limits), range > 0"),
        (Parameter("kappa", float, 1e-6, "", maximum=10), "kappa: float, default 1e-06, range <= 10"),
        (Parameter("Re", float, 0.5, "", minimum=0, maximum=2, exclusive_minimum=True), "Re: float, default 0.5, range (0, 2]"),
        (Parameter("save", bool, True, ""), "save: bool, default true"),
        (Parameter("seed", int, 0, ""), "seed: int, default 0"),
    ],
)
def test_describe(parameter, line) -> None:
    assert parameter.describe() == line


def test_a_malformed_parameter_fails_where_it_is_declared() -> None:
    with pytest.raises(TypeError, match="kind must be int, float, str or bool"):
        Parameter("q", list, None, "")
    with pytest.raises(ParameterError, match="parameter 'nx' = 2 is out of range"):
        Parameter("nx", int, 2, "", minimum=4)


# --- shared parameters ----------------------------------------------------------------


def test_shared_parameters_defaults_and_order() -> None:
    parameters = {parameter.name: parameter for parameter in shared_parameters()}
    assert list(parameters) == ["nx", "Re", "scheme", "operators", "frame", "kernel", "dt", "t_end", "steady_tol"]
    assert parameters["kernel"].choices == tuple(KERNELS.names())
    assert parameters["scheme"].choices == ("explicit", "implicit1", "implicit2")
    assert parameters["operators"].choices == ("standard", "corrected")
    assert parameters["frame"].choices == ("lagrangian", "eulerian")
    assert parameters["dt"].default is None and parameters["steady_tol"].default is None
    with pytest.raises(ParameterError, match="allowed: int >= 4"):
        parameters["nx"].validate(3)
    for name in ("Re", "dt", "t_end", "steady_tol"):
        with pytest.raises(ParameterError, match="out of range; allowed: float > 0"):
            parameters[name].validate(0.0)


def test_shared_parameters_take_a_scenes_defaults_ranges_and_choices() -> None:
    parameters = {
        parameter.name: parameter
        for parameter in shared_parameters(nx=50, Re=(100.0, 0.01, 1e4), frame=("eulerian", ("eulerian",)), t_end=(5, None, 10), omit=["steady_tol"])
    }
    assert "steady_tol" not in parameters
    assert parameters["nx"].default == 50
    assert parameters["Re"].describe() == "Re: float, default 100, range [0.01, 10000]"
    assert parameters["frame"].describe() == "frame: str, default eulerian, one of eulerian"
    assert parameters["t_end"].describe() == "t_end: float, default 5, range (0, 10]"
    with pytest.raises(TypeError, match="not shared parameters: Reynolds"):
        shared_parameters(Reynolds=1.0)
    with pytest.raises(TypeError, match="rk4 not among"):
        shared_parameters(scheme=("rk4", ("rk4",)))
    with pytest.raises(TypeError, match="both set and omitted: nx"):
        shared_parameters(nx=8, omit=("nx",))
    with pytest.raises(ParameterError, match="parameter 'scheme' = 'explicit' is not allowed"):
        shared_parameters(scheme=("explicit", ("implicit2",)))


# --- scenes -------------------------------------------------------------------------------


def test_resolve_fills_defaults_validates_and_derives(scenes) -> None:
    decay = scenes["decay"]
    resolved = decay.resolve({"nx": "16", "Re": 20, "save_series": "false"})
    assert list(resolved) == decay.parameter_names()
    assert resolved["nx"] == 16 and resolved["Re"] == 20.0 and resolved["save_series"] is False
    assert resolved["dt"] == pytest.approx(0.1) and resolved["steady_tol"] is None
    assert decay.resolve({"dt": "0.01"})["dt"] == 0.01


def test_resolve_refuses_an_unknown_name_listing_the_allowed_ones(scenes) -> None:
    with pytest.raises(ParameterError) as caught:
        scenes["decay"].resolve({"nx": 8, "foo": 1})
    assert str(caught.value) == (
        "unknown parameter 'foo' for scene 'decay'; allowed: nx, Re, scheme, operators, frame, kernel, dt, t_end, "
        "amplitude, save_series, steady_tol"
    )


def test_register_scene_refuses_malformed_and_repeated_scenes(scenes) -> None:
    class Twice(Malformed):
        name = "twice"
        parameters = (Parameter("a", int, 1, ""), Parameter("a", int, 2, ""))

    with pytest.raises(TypeError, match="parameters declared twice: a"):
        register_scene(Twice())
    with pytest.raises(ValueError, match="scene 'decay' is registered twice"):
        register_scene(Decay())
    with pytest.raises(UnknownNameError, match="unknown scene 'nope'; allowed: decay, broken, malformed"):
        run_scene("nope", {})


# --- run_scene and the dataset ------------------------------------------------------------


def test_an_ok_run_gives_the_contracts_dataset(scenes) -> None:
    fractions: list[float] = []
    dataset, result = run_scene("decay", {"nx": 6, "Re": 10, "dt": 0.1}, fractions.append)
    assert result.status == "ok" and dataset.attrs["status"] == "ok"
    assert fractions == pytest.approx(np.arange(1, 21) / 20)
    assert dict(dataset.sizes) == {"particle": 36, "t": 21}  # CF keeps "time" for dated times
    for name in ("x", "y", "u", "v", "p", "volume", "kind", "near_wall"):
        assert dataset[name].dims == ("particle",)
    assert dataset["kind"].dtype == np.int8 and dataset["near_wall"].dtype == np.int8
    assert dataset["kinetic_energy"].dims == ("t",)
    for name in ("n_steps", "t_final", "amplitude_error", "converged", "wall_time"):
        assert dataset[name].dims == ()
    assert int(dataset["n_steps"]) == 20 and float(dataset["t_final"]) == pytest.approx(2.0)
    # forward Euler is first order: the error is about dt * t (2/Re)^2 / 2 = 0.004
    assert 0.002 < float(dataset["amplitude_error"]) < 0.006
    assert float(dataset["wall_time"]) >= 0
    for name in dataset.variables:
        assert dataset[name].attrs["units"] and dataset[name].attrs["long_name"], name
    assert dataset["wall_time"].attrs["units"] == "s"
    assert dataset["u"].attrs["long_name"] == "velocity along x (units of U)"
    assert dataset["amplitude_error"].attrs["long_name"] == "relative error of the amplitude against exp(-2t/Re)"
    assert dataset["kinetic_energy"].attrs["long_name"] == "kinetic energy"
    assert dataset["kind"].attrs["flag_meanings"] == "fluid wall solid"
    attrs = dataset.attrs
    assert attrs["scene"] == "decay" and attrs["reason"] == "" and attrs["failed_step"] == -1
    assert attrs["Conventions"] == "CF-1.11" and attrs["title"].startswith("ekflow scene decay")
    assert attrs["source"].startswith("ekflow ") and attrs["solver_version"] and attrs["git_commit"]
    assert "ekflow scene decay --set nx=6 --set Re=10.0" in attrs["history"]
    assert json.loads(attrs["parameters"]) == {**scenes["decay"].resolve({"nx": 6, "Re": 10, "dt": 0.1})}


def test_a_diverged_run_keeps_its_record(scenes) -> None:
    dataset, result = run_scene("decay", {"Re": 1, "dt": 3, "t_end": 30})
    assert result.status == "diverged" and result.failed_step == 9
    assert result.reason == "amplitude 1.95e+06 > 1e+06 (dt above the stability limit Re)"
    assert dataset.attrs["status"] == "diverged" and dataset.attrs["failed_step"] == 9
    assert dataset.attrs["reason"] == result.reason
    assert int(dataset["n_steps"]) == 9 and "particle" not in dataset.dims


def test_an_exception_becomes_a_failed_run_with_a_dataset(scenes) -> None:
    dataset, result = run_scene("broken", {"nx": 8})
    assert result.status == "failed"
    assert result.reason == "LinAlgError: matrix is singular at row 3"
    assert dataset.attrs["reason"] == result.reason and dataset.attrs["status"] == "failed"
    assert float(dataset["wall_time"]) >= 0
    assert json.loads(dataset.attrs["parameters"])["nx"] == 8


def test_a_malformed_result_becomes_a_failed_run(scenes) -> None:
    dataset, result = run_scene("malformed", {})
    assert result.status == "failed"
    assert result.reason.startswith("invalid result: InvalidResultError: fields must share the particle dimension")
    assert dataset.attrs["parameters"] == "{}"


@pytest.mark.parametrize(
    ("result", "message"),
    [
        (SceneResult({"x": np.zeros((2, 2))}, {}), "'x' must be 1-d"),
        (SceneResult({"x": np.array(["a"])}, {}), "'x' must be numeric"),
        (SceneResult({"kind": np.array([0, 5])}, {}), "'kind' must hold the integers 0 (fluid), 1 (wall), 2 (solid)"),
        (SceneResult({}, {"e": "small"}), "diagnostic 'e' must be a number"),
        (SceneResult({}, {}, series={"energy": np.zeros(3)}), "series must include 'time'"),
        (SceneResult({"x": np.zeros(2)}, {"x": 1.0}), "names used twice or reserved: x"),
        (SceneResult({}, {"wall_time": 1.0}), "names used twice or reserved: wall_time"),
        (SceneResult({}, {}, status="crashed"), "status 'crashed' is not one of ok, failed, diverged"),
        (SceneResult({}, {}, units={"typo": "m"}), "variables that do not exist: typo"),
    ],
)
def test_scene_dataset_refuses_results_outside_the_contract(result, message) -> None:
    with pytest.raises(ValueError) as caught:
        scene_dataset(Malformed(), {}, result, 0.0)
    assert message in str(caught.value)


def test_the_dataset_round_trips_through_netcdf(scenes, tmp_path: Path) -> None:
    dataset, _ = run_scene("decay", {"nx": 4, "t_end": 0.5})
    path = write_netcdf_atomically(dataset, tmp_path / "runs" / "decay.nc")
    with xr.open_dataset(path) as stored:
        xr.testing.assert_allclose(stored, dataset)
        assert stored.attrs["parameters"] == dataset.attrs["parameters"]
        assert json.loads(stored.attrs["parameters"])["steady_tol"] is None
        assert int(stored.attrs["failed_step"]) == -1 and stored.attrs["reason"] == ""
        assert stored["kind"].dtype == np.int8 and int(stored["converged"]) == 1
        assert stored["wall_time"].attrs["units"] == "s" and stored["t"].attrs["units"] == "1"
        for name in stored.variables:
            assert set(dataset[name].attrs) <= set(stored[name].attrs), name

    for name, overrides in (("broken", {}), ("decay", {"Re": 1, "dt": 3, "t_end": 30})):
        dataset, result = run_scene(name, overrides)
        path = write_netcdf_atomically(dataset, tmp_path / f"{name}.nc")
        with xr.open_dataset(path) as stored:
            assert stored.attrs["status"] == result.status and stored.attrs["reason"] == result.reason
            assert int(stored.attrs["failed_step"]) == (-1 if result.failed_step is None else result.failed_step)


def test_bad_input_raises_before_anything_runs(scenes) -> None:
    with pytest.raises(ParameterError, match="parameter 'nx' = '2.5' is not an integer"):
        run_scene("decay", {"nx": "2.5"})


@pytest.mark.parametrize("name", SCENES.names() or [pytest.param(None, marks=pytest.mark.skip(reason="no scene registered yet"))])
def test_every_registered_scene_resolves_its_defaults(name) -> None:
    scene = SCENES[name]
    assert scene.description and scene.reference
    resolved = scene.resolve({})
    assert list(resolved)[: len(scene.parameters)] == scene.parameter_names()
    json.dumps(resolved, default=lambda value: value.item())
    for parameter in scene.parameters:
        assert parameter.describe().startswith(f"{parameter.name}: ")


# --- the progress bar ---------------------------------------------------------------------


class Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_the_progress_bar_is_silent_off_a_terminal() -> None:
    stream = io.StringIO()
    with ProgressBar("decay", stream=stream) as progress:
        for fraction in (0.0, 0.5, 1.0):
            progress(fraction)
    assert stream.getvalue() == ""


def test_the_progress_bar_throttles_and_ends_its_line() -> None:
    now = [0.0]
    stream = Terminal()
    progress = ProgressBar("decay", stream=stream, width=10, min_interval=1.0, clock=lambda: now[0])
    progress(0.1)
    now[0] = 0.5
    progress(0.2)  # too soon: not drawn
    now[0] = 2.0
    progress(float("nan"))  # ignored
    progress(0.5)
    progress(1.0)  # the end is always drawn
    progress(1.0)
    text = stream.getvalue()
    assert text.count("\r") == 3 and text.endswith("\n") and text.count("\n") == 1
    assert "decay [#####.....]  50%" in text and "[##########] 100%" in text


def test_closing_an_unfinished_progress_bar_ends_its_line() -> None:
    stream = Terminal()
    with ProgressBar("decay", stream=stream) as progress:
        progress(0.3)
    assert stream.getvalue().endswith("\n") and stream.getvalue().count("\n") == 1
    untouched = Terminal()
    ProgressBar("decay", stream=untouched).close()
    assert untouched.getvalue() == ""
