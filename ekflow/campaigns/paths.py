"""Where a campaign may write: its output folder, confined and owned.

A campaign file names its ``output``; the file may come from someone else, so the folder it
names must lie below the campaign file's own folder or the current folder (``~`` is the
user's home, and ``..`` or an absolute path that leads elsewhere is refused). Only
``ekflow run --output DIR``, typed by the user, may point anywhere.

An existing folder is only used when it is empty or is already an ekflow campaign output (it
has the :data:`MARKER` file, or, from before the marker, ``campaign.yaml`` with
``provenance.json``): ``output: .`` in a folder of someone's files must not overwrite them.
"""

from __future__ import annotations

import os
from pathlib import Path

from ekflow.campaigns.errors import CampaignError

MARKER = ".ekflow-campaign"
LOCK_NAME = ".lock"


def expand_output(text: str | Path) -> Path:
    """``text`` as a path, ``~`` expanded to the user's home (not a literal ``~`` folder)."""
    return Path(os.path.expanduser(str(text)))


def confinement_problem(output: Path, campaign_file: Path | str) -> str | None:
    """Why ``output`` may not be written for a campaign read from ``campaign_file``, or ``None``.

    Parameters
    ----------
    output
        The output folder, relative to the current folder or absolute (``~`` expanded).
    campaign_file
        The campaign file it was read from.
    """
    target = Path(os.path.abspath(output))
    allowed = [Path(os.path.abspath(campaign_file)).parent, Path(os.path.abspath(os.getcwd()))]
    # abspath, not resolve: the names are judged as written ("../.." is refused), and a
    # symlink the user made inside an allowed folder is theirs to make.
    if any(target == root or root in target.parents for root in allowed):
        return None
    return (
        f"{str(output)!r} ({target}) is outside the campaign file's folder ({allowed[0]}) and the current "
        f"folder ({allowed[1]}); allowed: a folder below either, or 'ekflow run FILE --output DIR' for any other"
    )


def is_campaign_output(folder: Path) -> bool:
    """Whether ``folder`` is an ekflow campaign output (see the module's text)."""
    if (folder / MARKER).is_file():
        return True
    return (folder / "campaign.yaml").is_file() and (folder / "provenance.json").is_file()


def check_output_owned(folder: Path) -> None:
    """Refuse an existing, non-empty ``folder`` that is not a campaign output.

    Raises
    ------
    CampaignError
        One line naming the folder; also when ``output`` is a file.
    """
    if not folder.exists():
        return
    if not folder.is_dir():
        raise CampaignError(f"output: {folder} is a file, not a folder; allowed: a new or empty folder, or a campaign output")
    try:
        # the lock (and its takeover guard) alone is ekflow's own: a run stopped before writing
        empty = all(entry.name == LOCK_NAME or entry.name.startswith(LOCK_NAME + ".") for entry in folder.iterdir())
    except OSError as error:
        raise CampaignError(f"output: cannot read {folder}: {error.strerror or error}") from None
    if not empty and not is_campaign_output(folder):
        raise CampaignError(
            f"output: {folder} exists and holds files that are not an ekflow campaign's (no {MARKER}); "
            "allowed: a new or empty folder, or a campaign output"
        )
