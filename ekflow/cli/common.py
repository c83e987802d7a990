"""What every ``ekflow`` command shares: exit codes, the usage error, small parsers."""

from __future__ import annotations

import shlex
from typing import Any

EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_DIVERGED = 3
EXIT_INTERRUPTED = 130


class UsageError(ValueError):
    """Bad input from the user: reported in one line, exit code 2."""


def comma_list(text: str) -> list[str]:
    """``"a, b,,c"`` as ``["a", "b", "c"]``."""
    return [item.strip() for item in text.split(",") if item.strip()]


def command_line(arguments: Any) -> str:
    """The command as typed, for provenance: ``ekflow run c.yaml t_end=2``."""
    return "ekflow " + " ".join(shlex.quote(item) for item in arguments.argv)


def os_error(error: OSError, where: object) -> str:
    """``cannot write FILE: No space left on device``, in one line."""
    reason = error.strerror or " ".join(str(error).split()) or type(error).__name__
    return f"cannot write {error.filename or where}: {reason}"
