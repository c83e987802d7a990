"""ekflow's service layer: studies, scenes, campaigns, xarray/netCDF results, the CLI.

Importing :mod:`ekflow` imports nothing heavy: :func:`open_campaign` and :func:`open_run` load
xarray and the campaign modules when first used, so that ``ekflow run`` can start its workers'
process before its own imports (:mod:`ekflow.campaigns.forkserver`).
"""

from typing import Any

from solver import __version__

__all__ = ["__version__", "open_campaign", "open_run"]


def __getattr__(name: str) -> Any:
    if name in ("open_campaign", "open_run"):
        from ekflow.campaigns import collect

        return getattr(collect, name)
    raise AttributeError(f"module 'ekflow' has no attribute {name!r}")
