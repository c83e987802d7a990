"""Observed orders of convergence: the slope of log error against log h.

h is the particle spacing in units of the reference length, 1/nx, so a second-order method
gives a slope of 2 whatever the scene's own h/dx is.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def fit_order(spacing: Sequence[float], error: Sequence[float]) -> float:
    """Least-squares slope of log(error) against log(spacing).

    Parameters
    ----------
    spacing, error
        One value per run; runs whose error is not finite and positive are left out.

    Returns
    -------
    float
        The observed order, NaN when fewer than two distinct spacings remain.
    """
    spacing, error = np.asarray(spacing, dtype=float), np.asarray(error, dtype=float)
    usable = np.isfinite(spacing) & np.isfinite(error) & (spacing > 0) & (error > 0)
    if np.unique(spacing[usable]).size < 2:
        return float("nan")
    slope, _ = np.polyfit(np.log(spacing[usable]), np.log(error[usable]), 1)
    return float(slope)
