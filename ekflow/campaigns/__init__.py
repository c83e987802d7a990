"""Campaigns: a YAML file sweeping a scene's parameters, run on dask, stored as netCDF.

- :mod:`~ekflow.campaigns.yamlsafe` and :mod:`~ekflow.campaigns.schema`: the campaign file,
  parsed within bounds and validated into a :class:`Campaign`;
- :mod:`~ekflow.campaigns.paths`: where it may write (confined, owned output folders);
- :mod:`~ekflow.campaigns.expand`: its runs and their content-hash keys;
- :mod:`~ekflow.campaigns.bounds`: the largest run's memory against a worker's, before launch;
- :mod:`~ekflow.campaigns.store` and :mod:`~ekflow.campaigns.lock`: the output folder, its lock
  (a lock file that holds on NFS), manifest and provenance;
- :mod:`~ekflow.campaigns.records`: the journal, and which run files can be trusted;
- :mod:`~ekflow.campaigns.clusters`, :mod:`~ekflow.campaigns.slurm_jobs`,
  :mod:`~ekflow.campaigns.dispatch` and :mod:`~ekflow.campaigns.execute`: dask, SLURM jobs,
  the run loop, and one ``ekflow run``; :mod:`~ekflow.campaigns.forkserver`, the process
  local workers are forked from;
- :mod:`~ekflow.campaigns.collect`: ``campaign.nc``, :func:`open_campaign`, :func:`open_run`.

The names below are loaded from their modules when first used (importing the package alone
imports nothing heavy).
"""

from importlib import import_module
from typing import Any

#: Each public name and the module that defines it.
_WHERE = {
    "collect_folder": "collect",
    "open_campaign": "collect",
    "open_run": "collect",
    "CampaignBusyError": "errors",
    "CampaignError": "errors",
    "CampaignOutcome": "execute",
    "run_campaign": "execute",
    "Run": "expand",
    "expand_runs": "expand",
    "run_key": "expand",
    "Campaign": "schema",
    "ClusterSpec": "schema",
    "load_campaign": "schema",
}
__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'ekflow.campaigns' has no attribute {name!r}")
    return getattr(import_module(f"ekflow.campaigns.{_WHERE[name]}"), name)


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
