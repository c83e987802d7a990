"""The errors of the campaign service that the command line reports in one line.

:class:`CampaignError` is bad input (exit 2, nothing written); :class:`ClusterError` is a
cluster that cannot be started or reached (exit 1; the runs already done are kept).
"""

from __future__ import annotations


class CampaignError(ValueError):
    """A campaign file or output folder that cannot be used; the message is one line.

    It subclasses ``ValueError`` so that ``ekflow``'s command line reports it like every other
    bad input: ``ekflow: error: MESSAGE`` on stderr, exit code 2, nothing written.
    """


class CampaignBusyError(CampaignError):
    """Another ``ekflow run`` holds the output folder's lock."""


class ClusterError(RuntimeError):
    """The campaign's cluster could not be started or reached; the message is one line."""
