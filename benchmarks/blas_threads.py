"""The small Taylor-Green case as a user runs it, with the default BLAS threads and with one.

``python benchmarks/blas_threads.py [--repeats 6]`` runs ``ekflow scene taylor_green --set
nx=20 --set t_end=0.1`` as a whole process (imports included), alternating the default
environment and ``OPENBLAS_NUM_THREADS=1``, and prints the median wall time of each and their
ratio (docs/performance.md, "BLAS threads"). Run it while the machine is busy to see the cost
a threaded BLAS has under load.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

COMMAND = ["scene", "taylor_green", "--set", "nx=20", "--set", "t_end=0.1"]


def one_run(environment: dict[str, str], out: Path) -> float:
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "ekflow.cli", *COMMAND, "--out", str(out)], env=environment, check=True, capture_output=True)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=6)
    repeats = parser.parse_args().repeats
    default = {key: value for key, value in os.environ.items() if key != "OPENBLAS_NUM_THREADS"}
    single = {**default, "OPENBLAS_NUM_THREADS": "1"}
    times: dict[str, list[float]] = {"default": [], "OPENBLAS_NUM_THREADS=1": []}
    with tempfile.TemporaryDirectory() as folder:
        one_run(default, Path(folder) / "warm.nc")  # compile once, outside the timing
        for _ in range(repeats):
            times["default"].append(one_run(default, Path(folder) / "a.nc"))
            times["OPENBLAS_NUM_THREADS=1"].append(one_run(single, Path(folder) / "b.nc"))
    load = os.getloadavg()[0]
    for name, values in times.items():
        print(f"{name:<24} median {statistics.median(values):.2f} s  ({' '.join(f'{v:.2f}' for v in values)})")
    ratio = statistics.median(times["default"]) / statistics.median(times["OPENBLAS_NUM_THREADS=1"])
    print(f"ratio {ratio:.2f} (load average {load:.1f}, {os.cpu_count()} cores)")


if __name__ == "__main__":
    main()
