"""Timing helper shared by the benchmarks (run as scripts, so this folder is on the path)."""

from __future__ import annotations

import time
from typing import Callable

import numpy as np


def median_time(function: Callable[[], object], repeats: int, warmup: int = 0) -> float:
    """Median wall time of ``repeats`` calls of ``function``, after ``warmup`` untimed ones."""
    for _ in range(warmup):
        function()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return float(np.median(times))
