"""A scene runs with one BLAS thread: a threaded OpenBLAS made the small Taylor-Green case 4x slower on a busy machine."""

from __future__ import annotations

from threadpoolctl import threadpool_info

from ekflow.scenes import SCENES, run_scene


def test_a_scene_runs_with_one_blas_thread(monkeypatch) -> None:
    scene = SCENES["gouy_chapman"]
    original = type(scene).run
    seen: list[list[int]] = []

    def recording(self, parameters, progress=None):
        seen.append([pool["num_threads"] for pool in threadpool_info() if pool["user_api"] == "blas"])
        return original(self, parameters, progress)

    monkeypatch.setattr(type(scene), "run", recording)
    _, result = run_scene("gouy_chapman", {"nx": 20})
    assert result.status == "ok" and seen and seen[0] and set(seen[0]) == {1}
