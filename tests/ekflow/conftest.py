"""Fixtures shared by the campaign tests."""

from __future__ import annotations

import os

import pytest

from ekflow.campaigns.clusters import local_cluster


def _warm() -> int:
    import ekflow.scenes  # noqa: F401 - the first run on a worker must not pay the imports

    return os.getpid()


@pytest.fixture(scope="module")
def client():
    """A local cluster of 2 one-thread workers, warmed, one per test module (a module may kill workers)."""
    from distributed import Client

    cluster = local_cluster(2, 1, retries=1, dashboard_address=":0")
    with Client(cluster) as started:
        started.run(_warm)
        yield started
    cluster.close()
