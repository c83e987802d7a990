"""Hostile campaign files and oversized runs: refused in one line, quickly, in little memory.

Time and memory are asserted loosely (10 s, 200 MB of Python allocations) so that a loaded
machine does not fail them; ``benchmarks/campaign_overhead.py --parsing`` prints the times.
"""

from __future__ import annotations

import time
import tracemalloc
from pathlib import Path

import pytest

from ekflow.campaigns import expand_runs, load_campaign
from ekflow.campaigns.task import execute_run
from ekflow.cli import main

HEADER = "name: h\nscene: taylor_green\nparameters: {nx: 8, t_end: 0.01}\n"


def alias_bomb() -> str:
    """Nine levels of nested aliases, each nine times the one before: 9^9 values from 1 KB."""
    lines = ['a0: &a0 ["x", "x", "x", "x", "x", "x", "x", "x", "x"]']
    for level in range(1, 10):
        previous = f"*a{level - 1}"
        lines.append(f"a{level}: &a{level} [{', '.join([previous] * 9)}]")
    return HEADER + "\n".join(lines) + "\nsweep: {grid: {Re: [1.0]}}\n"


def deep_nesting(levels: int = 500) -> str:
    return HEADER + "sweep: " + "[" * levels + "]" * levels + "\n"


def big_list(megabytes: int = 39) -> str:
    count = megabytes * (1 << 20) // 10
    return HEADER + "sweep:\n  grid:\n    Re: [" + ", ".join(["1.0000001"] * count) + "]\n"


@pytest.mark.parametrize("maker", [alias_bomb, deep_nesting, big_list], ids=["alias-bomb", "nesting-500", "list-39MB"])
def test_hostile_yaml_is_refused_in_one_line_quickly_and_in_little_memory(
    tmp_path: Path, capsys: pytest.CaptureFixture, maker
) -> None:
    path = tmp_path / "h.yaml"
    path.write_text(maker())
    tracemalloc.start()
    start = time.perf_counter()
    try:
        code = main(["validate", str(path)])
        elapsed = time.perf_counter() - start
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    error = capsys.readouterr().err
    assert code == 2 and error.count("\n") == 1 and error.startswith(f"ekflow: error: {path}"), error
    assert elapsed < 10 and peak < 200e6, (elapsed, peak)


def test_validate_dev_zero_is_one_line(capsys: pytest.CaptureFixture) -> None:
    assert main(["validate", "/dev/zero"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "larger than 1 MiB" in error


def test_a_zip_list_may_repeat_a_value_but_not_a_whole_run(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "z.yaml"
    path.write_text(HEADER.replace("nx: 8, ", "") + "sweep:\n  zip:\n    nx: [8, 12, 16]\n    dt: [0.01, 0.01, 0.005]\n")
    runs = expand_runs(load_campaign(path))
    assert [run.swept for run in runs] == [{"nx": 8, "dt": 0.01}, {"nx": 12, "dt": 0.01}, {"nx": 16, "dt": 0.005}]
    path.write_text(HEADER.replace("nx: 8, ", "") + "sweep:\n  zip:\n    nx: [8, 8]\n    dt: [0.01, 0.01]\n")
    assert main(["validate", str(path)]) == 2
    assert "runs 0 and 1 (nx=8 dt=0.01) are the same run" in capsys.readouterr().err


def test_a_time_step_that_overflows_the_step_count_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "d.yaml"
    path.write_text(HEADER + "sweep: {grid: {dt: [5e-324, 0.01]}}\n")
    assert main(["validate", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "parameter 'dt'" in error and "allowed: dt >= t_end / 1e+09" in error
    assert main(["scene", "taylor_green", "--set", "dt=5e-324", "--out", str(tmp_path / "x.nc")]) == 2
    assert "parameter 'dt'" in capsys.readouterr().err and not (tmp_path / "x.nc").exists()


def test_a_run_too_large_for_a_worker_is_refused_with_its_estimate(
    tmp_path: Path, capsys: pytest.CaptureFixture, monkeypatch: pytest.MonkeyPatch
) -> None:
    import ekflow.campaigns.bounds as bounds

    monkeypatch.setattr(bounds, "machine_memory", lambda: 8.0 * (1 << 30))
    path = tmp_path / "big.yaml"
    path.write_text(
        "name: big\nscene: taylor_green\nparameters: {dim: 3, frame: eulerian}\nsweep: {grid: {nx: [50, 1000]}}\n"
        f"cluster: {{workers: 1}}\noutput: {tmp_path / 'big'}\n"
    )
    for command in ("validate", "run"):
        assert main([command, str(path)]) == 2
        error = capsys.readouterr().err
        assert error.count("\n") == 1 and "run 1 (nx=1000) needs about 4e+06 particles" in error, error
        assert "GiB of memory, more than a worker has (8.0 GiB" in error
    assert not (tmp_path / "big").exists()


def test_threads_beyond_the_cores_are_refused(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    path = tmp_path / "t.yaml"
    path.write_text(HEADER + "sweep: {grid: {Re: [1.0]}}\ncluster: {threads_per_worker: 300}\n")
    assert main(["validate", str(path)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "cluster.threads_per_worker: 300 threads on a machine of" in error


def test_running_out_of_memory_is_retryable_and_writes_no_result(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from ekflow.campaigns.records import inspect_folder
    from ekflow.campaigns.store import Layout
    from ekflow.scenes import SCENES

    scene = SCENES["taylor_green"]

    def exhausted(parameters, progress=None):
        raise MemoryError("Unable to allocate 7.45 GiB for an array")

    monkeypatch.setattr(type(scene), "run", lambda self, parameters, progress=None: exhausted(parameters))
    layout = Layout(tmp_path)
    run_file = layout.run_file("abcd")
    summary = execute_run("taylor_green", scene.resolve({"nx": 8}), str(run_file), "runs/abcd.nc", "test")
    assert summary["status"] == "failed" and summary["retryable"] and not summary["file_written"]
    assert "out of memory" in summary["reason"] and "MemoryError" in summary["reason"]
    assert not run_file.exists()
    # recorded like this, the run is not done: the next ekflow run tries it again
    state = inspect_folder(layout, ["abcd"], {"abcd": {**summary, "key": "abcd"}})
    assert state.finished == {} and "abcd" in state.unfinished
