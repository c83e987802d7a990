"""The clusters a campaign can use, checked without SLURM or a remote scheduler."""

from __future__ import annotations

import os
from pathlib import Path

from ekflow.campaigns import load_campaign
from ekflow.campaigns.clusters import slurm_cluster
from ekflow.campaigns.schema import ClusterSpec, default_workers


def test_the_slurm_job_script_sizes_workers_and_exports_numba_threads(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(
        "name: s\nscene: taylor_green\nsweep: {grid: {Re: [1.0]}}\n"
        'cluster: {slurm: {cores: 16, memory: "64GiB", jobs: 4, walltime: "02:00:00", queue: compute},'
        " threads_per_worker: 4}\n"
    )
    campaign = load_campaign(path)
    cluster = slurm_cluster(campaign.cluster, retries=1, dashboard_address=":0")
    try:
        script = cluster.job_script()
    finally:
        cluster.close()
    assert "#SBATCH -p compute" in script
    assert "#SBATCH --cpus-per-task=16" in script
    assert "#SBATCH -t 02:00:00" in script
    assert "export NUMBA_NUM_THREADS=4" in script
    # 16 cores in workers of 4 threads: 4 worker processes per job
    assert "--nworkers 4" in script and "--nthreads 4" in script
    assert script.index("export NUMBA_NUM_THREADS=4") < script.index("distributed.cli.dask_worker")


def test_local_workers_default_to_one_per_core_and_never_more_than_runs_or_cores() -> None:
    # more workers than cores only share them: capped (6 workers on 2 cores spawned 6)
    assert default_workers(ClusterSpec(workers=8), runs=3) == min(3, os.cpu_count() or 1)
    assert default_workers(ClusterSpec(workers=6), runs=100) == min(6, os.cpu_count() or 1)
    assert default_workers(ClusterSpec(workers=2), runs=10) == 2
    assert 1 <= default_workers(ClusterSpec(), runs=1000) <= 1000
    assert default_workers(ClusterSpec(threads_per_worker=10**6), runs=5) == 1


def test_a_local_cluster_leaves_the_campaign_process_numba_alone() -> None:
    """The workers get NUMBA_NUM_THREADS = threads_per_worker; the campaign process keeps its own.

    distributed's ``pre-spawn-environ`` would write the variable into this process for good,
    and numba here would then refuse to compile anything after its pool started.
    """
    import os

    import numba
    from distributed import Client

    from ekflow.campaigns.clusters import local_cluster
    from ekflow.campaigns.task import pin_numba_threads

    before = os.environ.get("NUMBA_NUM_THREADS")
    cluster = local_cluster(1, 1, retries=0, dashboard_address=":0")
    try:
        with Client(cluster) as client:

            def pinned() -> tuple[str | None, int]:
                pin_numba_threads()
                return os.environ.get("NUMBA_NUM_THREADS"), numba.get_num_threads()

            assert set(client.run(pinned).values()) == {("1", 1)}
    finally:
        cluster.close()
    assert os.environ.get("NUMBA_NUM_THREADS") == before
    numba.njit(lambda x: x + 1)(1)  # a fresh compilation reloads numba's configuration
