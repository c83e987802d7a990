"""A screenshot of the dask dashboard while the quickstart campaign runs (docs/figures/dashboard.png).

    python tools/dashboard_screenshot.py [--out docs/figures/dashboard.png] [--delay 12]

Starts ``ekflow run campaigns/quickstart.yaml`` into a temporary folder, waits for the
dashboard link it prints, lets the runs start for ``--delay`` seconds, and has headless
Chromium (Debian's ``chromium`` package, driven by :mod:`cdp_screenshot`) save the
dashboard's status page; the campaign then finishes and its folder is removed.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from cdp_screenshot import screenshot

REPOSITORY = Path(__file__).resolve().parents[1]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPOSITORY / "docs" / "figures" / "dashboard.png"))
    parser.add_argument("--delay", type=float, default=12.0, help="seconds between the dashboard link and the screenshot")
    arguments = parser.parse_args()
    if shutil.which("chromium") is None and shutil.which("chromium-browser") is None:
        print("chromium not found: apt-get install chromium", file=sys.stderr)
        return 1
    with tempfile.TemporaryDirectory() as folder:
        campaign = subprocess.Popen(
            [sys.executable, "-m", "ekflow.cli", "run", str(REPOSITORY / "campaigns" / "quickstart.yaml"), "--output", f"{folder}/quickstart"],
            stdout=subprocess.PIPE, text=True, cwd=REPOSITORY,
        )
        link = None
        lines: list[str] = []
        for line in campaign.stdout:
            lines.append(line)
            found = re.search(r"dashboard: (http://\S+)", line)
            if found:
                link = found.group(1)
                break
        if link is None:
            print("no dashboard link in: " + "".join(lines), file=sys.stderr)
            return 1
        threading.Thread(target=lambda: [lines.append(line) for line in campaign.stdout], daemon=True).start()
        time.sleep(arguments.delay)
        out = Path(arguments.out).resolve()
        out.parent.mkdir(parents=True, exist_ok=True)
        screenshot(link, out, wait=8.0)
        campaign.wait(timeout=1200)
    print(f"wrote {out} ({link}, {len(lines)} lines from the campaign, exit {campaign.returncode})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
