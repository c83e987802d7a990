"""ekflow's service layer: studies, scenes, campaigns, xarray/netCDF results, the CLI."""

from solver import __version__

from ekflow.campaigns.collect import open_campaign, open_run

__all__ = ["__version__", "open_campaign", "open_run"]
