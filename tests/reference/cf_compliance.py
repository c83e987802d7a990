"""The errors the IOOS compliance-checker finds in a netCDF file against CF-1.11.

``compliance-checker`` (a test dependency) carries the CF standard-name table in its
package, so it runs offline. An error is a failed check of high priority (the checker's
"Errors"); warnings (medium) and suggestions (low) are not counted.
"""

from __future__ import annotations

import json
import tempfile
import warnings
from pathlib import Path

from compliance_checker.runner import CheckSuite, ComplianceChecker

CHECKER = "cf:1.11"
_SUITE = CheckSuite()
with warnings.catch_warnings():  # the checker's deprecated IOOS SOS plugins warn on loading
    warnings.simplefilter("ignore", DeprecationWarning)
    _SUITE.load_all_available_checkers()


def cf_errors(path: Path | str) -> list[str]:
    """Every error message of the cf:1.11 check of ``path`` (empty: compliant)."""
    with tempfile.TemporaryDirectory() as folder:
        report = Path(folder) / "report.json"
        ComplianceChecker.run_checker(
            str(path), [CHECKER], verbose=0, criteria="normal", output_filename=str(report), output_format="json"
        )
        result = json.loads(report.read_text())[CHECKER]
    errors = []
    for check in result["high_priorities"]:
        scored, possible = check["value"]
        if scored < possible:
            errors += [f"{check['name']}: {message}" for message in check["msgs"]] or [f"{check['name']}: failed"]
    return errors
