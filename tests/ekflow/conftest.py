"""Fixtures shared by the campaign tests, and the path of the independent reference solvers.

``tests/reference`` (``voxel_fv``) joins the import path here, not from a ``tests/conftest.py``:
pytest would put ``tests/`` itself on the path for that one, where its folders ``solver`` and
``ekflow`` shadow the installed packages of the same names (``pytest`` run without ``-m``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

from ekflow.campaigns.clusters import local_cluster

REFERENCE = str(Path(__file__).resolve().parents[1] / "reference")
if REFERENCE not in sys.path:
    sys.path.insert(0, REFERENCE)


def _warm() -> int:
    import ekflow.scenes  # noqa: F401 - the first run on a worker must not pay the imports

    return os.getpid()


@pytest.fixture(scope="module")
def client():
    """A local cluster of 2 one-thread workers, warmed, one per test module (a module may kill workers)."""
    import dask
    from distributed import Client

    from ekflow.campaigns.clusters import KEEP_NANNIES

    # as campaign_client does: a worker restarted by one test and killed by the next must come back
    with dask.config.set(KEEP_NANNIES):
        cluster = local_cluster(2, 1, retries=1, dashboard_address=":0")
        with Client(cluster) as started:
            started.run(_warm)
            yield started
        cluster.close()
