"""Campaigns: a YAML file sweeping a scene's parameters, run on dask, stored as netCDF.

- :mod:`~ekflow.campaigns.schema`: the campaign file, validated into a :class:`Campaign`;
- :mod:`~ekflow.campaigns.expand`: its runs and their content-hash keys;
- :mod:`~ekflow.campaigns.store`: the output folder, its lock, manifest and provenance;
- :mod:`~ekflow.campaigns.clusters` and :mod:`~ekflow.campaigns.execute`: dask and the run loop;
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
