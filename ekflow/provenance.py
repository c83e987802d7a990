"""Provenance attributes that every file ekflow writes carries (CF-1.11)."""

from __future__ import annotations

import datetime as _dt
import functools
import importlib.metadata
import platform
import subprocess
from pathlib import Path

import solver

_REPOSITORY = Path(__file__).resolve().parent.parent
#: The packages whose versions decide a run's numbers (global attribute ``package_versions``).
NUMERIC_PACKAGES = ("numpy", "scipy", "numba", "pyamg", "xarray", "netCDF4")


@functools.cache
def package_versions() -> str:
    """``"python 3.11.9, numpy 1.26.4, ..."``: the interpreter and :data:`NUMERIC_PACKAGES`."""
    versions = [f"python {platform.python_version()}"]
    for package in NUMERIC_PACKAGES:
        try:
            versions.append(f"{package} {importlib.metadata.version(package)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{package} not installed")
    return ", ".join(versions)


@functools.lru_cache(maxsize=1)
def git_commit() -> str:
    """The commit of the source tree, with ``-dirty`` when it has changes; ``unknown`` outside git.

    Asked once per process (two ``git`` commands cost a 0.05 s run a fifth of its time): a
    campaign worker's runs carry the state of the tree at its first run.
    """
    try:
        commit = subprocess.run(
            ["git", "-C", str(_REPOSITORY), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10
        ).stdout.strip()
        if not commit:
            return "unknown"
        dirty = subprocess.run(
            ["git", "-C", str(_REPOSITORY), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return commit + ("-dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def provenance(title: str, command: str) -> dict[str, str]:
    """CF attributes plus the solver version, git commit and package versions."""
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")
    return {
        "Conventions": "CF-1.11",
        "title": title,
        "history": f"{now}: {command}",
        "source": f"ekflow {solver.__version__}",
        "solver_version": solver.__version__,
        "git_commit": git_commit(),
        "package_versions": package_versions(),
    }
