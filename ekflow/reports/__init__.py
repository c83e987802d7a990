"""``ekflow report``: speed against error, convergence orders, stability and trends, from campaigns.

- :mod:`~ekflow.reports.table`: ``campaign.nc`` as one table of runs;
- :mod:`~ekflow.reports.pareto` and :mod:`~ekflow.reports.orders`: the numbers;
- :mod:`~ekflow.reports.analysis`: those numbers for a campaign;
- :mod:`~ekflow.reports.runfiles`: time series and label maps from the run files;
- :mod:`~ekflow.reports.figures`, :mod:`~ekflow.reports.markdown`: the figures and the text;
- :mod:`~ekflow.reports.readme`: the README's generated section;
- :mod:`~ekflow.reports.build`: all of it, :func:`build_report`.
"""

from ekflow.reports.build import ReportOutcome, build_report
from ekflow.reports.table import CampaignTable, ReportError, read_campaign

__all__ = ["CampaignTable", "ReportError", "ReportOutcome", "build_report", "read_campaign"]
