"""``python -m ekflow.cli``: the ``ekflow`` command."""

from ekflow.cli import entry

entry()
