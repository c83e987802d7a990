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
  the run loop, and one ``ekflow run``;
- :mod:`~ekflow.campaigns.collect`: ``campaign.nc``, :func:`open_campaign`, :func:`open_run`.
"""

from ekflow.campaigns.collect import collect_folder, open_campaign, open_run
from ekflow.campaigns.errors import CampaignBusyError, CampaignError
from ekflow.campaigns.execute import CampaignOutcome, run_campaign
from ekflow.campaigns.expand import Run, expand_runs, run_key
from ekflow.campaigns.schema import Campaign, ClusterSpec, load_campaign

__all__ = [
    "Campaign",
    "CampaignBusyError",
    "CampaignError",
    "CampaignOutcome",
    "ClusterSpec",
    "Run",
    "collect_folder",
    "expand_runs",
    "load_campaign",
    "open_campaign",
    "open_run",
    "run_campaign",
    "run_key",
]
