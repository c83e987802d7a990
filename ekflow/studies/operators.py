"""The operator study: SPH gradient and Laplacian error against resolution (the seed's figure).

The test field is u(x, y) = sin x sin y on the periodic square [0, 2π]², whose gradient is
(cos x sin y, sin x cos y) and whose Laplacian is -2u. For each particle distribution,
resolution and operator family the study records the relative L2 error over all particles and
fits the observed order (the slope of log error against log h) per curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from solver.box import Box
from solver.kernels import KERNELS
from solver.operators import OPERATOR_FAMILIES, Stencil, make_operators
from solver.particles import make_particles

if TYPE_CHECKING:
    import xarray as xr

LENGTH = 2.0 * math.pi
FULL_NX = (25, 50, 100, 200)
QUICK_NX = (25, 50, 100)
NOISE_LEVELS = (0.05, 0.1, 0.2, 0.3)
OPERATORS = ("gradient", "laplacian")
#: The study's kernel and smoothing length. On disordered particles the corrected operators'
#: error is c₂h² + c₁εh·dx/h (the second term from the odd moments that disorder leaves, see
#: the README); a support of about 5 dx keeps c₁ small enough that the h² term dominates over
#: nx = 25 to 200. ``--h-per-dx`` shows the compact-support behaviour.
STUDY_KERNEL = "quintic_spline"
STUDY_H_PER_DX = 1.7


@dataclass(frozen=True)
class DistributionCase:
    """One curve of the study: a registered distribution and its noise amplitude."""

    distribution: str
    noise: float = 0.0

    @property
    def label(self) -> str:
        """Name used as the ``distribution`` coordinate (``perturbed_0.2``)."""
        return f"{self.distribution}_{self.noise:g}" if self.distribution == "perturbed" else self.distribution


def default_cases(noise_levels: tuple[float, ...] = NOISE_LEVELS) -> list[DistributionCase]:
    """Cartesian, perturbed at each noise level, and quasi-ordered."""
    return (
        [DistributionCase("cartesian")]
        + [DistributionCase("perturbed", noise) for noise in noise_levels]
        + [DistributionCase("quasi_ordered")]
    )


def exact_fields(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """u = sin x sin y, its gradient (N, 2) and its Laplacian -2u at ``points``."""
    x, y = points[:, 0], points[:, 1]
    u = np.sin(x) * np.sin(y)
    gradient = np.stack([np.cos(x) * np.sin(y), np.sin(x) * np.cos(y)], axis=1)
    return u, gradient, -2.0 * u


def relative_l2(approximate: np.ndarray, exact: np.ndarray) -> float:
    """‖approximate - exact‖₂ / ‖exact‖₂ over all particles (and components)."""
    return float(np.linalg.norm(approximate - exact) / np.linalg.norm(exact))


def fitted_rate(h: np.ndarray, error: np.ndarray) -> float:
    """Least-squares slope of log(error) against log(h)."""
    keep = np.isfinite(error) & (error > 0)
    if keep.sum() < 2:
        return float("nan")
    return float(np.polyfit(np.log(h[keep]), np.log(error[keep]), 1)[0])


def run_operator_study(
    nx_values: tuple[int, ...] = FULL_NX,
    families: tuple[str, ...] = tuple(OPERATOR_FAMILIES.names()),
    cases: list[DistributionCase] | None = None,
    kernel: str = STUDY_KERNEL,
    h_per_dx: float = STUDY_H_PER_DX,
    seed: int = 0,
) -> xr.Dataset:
    """Errors of the gradient and the Laplacian of sin x sin y for every curve of the study.

    Parameters
    ----------
    nx_values
        Particles along each side of the square.
    families
        Operator families (registered names).
    cases
        Distributions and noise amplitudes; :func:`default_cases` when None.
    kernel, h_per_dx
        Kernel and smoothing length in units of the particle spacing.
    seed
        Seed of the random distributions.

    Returns
    -------
    xarray.Dataset
        ``l2_error`` (family, operator, distribution, nx), ``rate`` (family, operator,
        distribution), ``h`` (nx), neighbour and fallback counts.
    """
    cases = default_cases() if cases is None else cases
    for family in families:
        OPERATOR_FAMILIES[family]
    support_per_dx = KERNELS[kernel].support * h_per_dx if math.isfinite(h_per_dx) and h_per_dx > 0 else None
    if support_per_dx is None:
        raise ValueError(f"h_per_dx must be a finite positive number, got {h_per_dx!r}")
    smallest = math.floor(2.0 * support_per_dx) + 1
    if min(nx_values) < smallest:
        raise ValueError(
            f"nx must be >= {smallest} with kernel {kernel} at h = {h_per_dx:g} dx"
            f" (its support, {support_per_dx:g} dx, must stay under half the period)"
        )
    box = Box.periodic_cube(LENGTH, 2)
    shape = (len(families), len(OPERATORS), len(cases), len(nx_values))
    error = np.full(shape, np.nan)
    fallbacks = np.zeros((len(cases), len(nx_values)), dtype=np.int64)
    neighbours = np.zeros((len(cases), len(nx_values)))
    for c, case in enumerate(cases):
        for n, nx in enumerate(nx_values):
            particles = make_particles(case.distribution, box, nx, noise=case.noise, seed=seed)
            stencil = Stencil.build(particles.points, particles.volume, box, h_per_dx * particles.spacing, kernel)
            neighbours[c, n] = stencil.mean_neighbours
            u, gradient, laplacian = exact_fields(particles.points)
            for f, family in enumerate(families):
                operators = make_operators(stencil, family)
                error[f, 0, c, n] = relative_l2(operators.gradient(u), gradient)
                error[f, 1, c, n] = relative_l2(operators.laplacian(u), laplacian)
                fallbacks[c, n] += getattr(operators, "n_laplacian_fallback", 0)
                fallbacks[c, n] += getattr(operators, "n_gradient_fallback", 0)
    h = np.array([h_per_dx * LENGTH / nx for nx in nx_values])
    rate = np.apply_along_axis(lambda curve: fitted_rate(h, curve), -1, error)
    coords = {
        "family": list(families),
        "operator": list(OPERATORS),
        "distribution": [case.label for case in cases],
        "nx": ("nx", np.asarray(nx_values), {"long_name": "particles along each side"}),
    }
    import xarray as xr  # on use: every command's parser reads this module's constants (ekflow.cli.study)

    dataset = xr.Dataset(
        {
            "l2_error": (
                ("family", "operator", "distribution", "nx"),
                error,
                {"long_name": "relative L2 error against the exact derivative", "units": "1"},
            ),
            "rate": (
                ("family", "operator", "distribution"),
                rate,
                {"long_name": "observed order: slope of log error against log h", "units": "1"},
            ),
            "h": ("nx", h, {"long_name": "smoothing length", "units": "1"}),
            "noise": ("distribution", [case.noise for case in cases], {"long_name": "noise amplitude / dx", "units": "1"}),
            "mean_neighbours": (("distribution", "nx"), neighbours, {"long_name": "mean neighbours per particle"}),
            "n_fallback": (
                ("distribution", "nx"),
                fallbacks,
                {"long_name": "particles whose corrected operators fell back to the standard form"},
            ),
        },
        coords=coords,
        attrs={
            "title": "SPH operator convergence study: u = sin x sin y on the periodic square [0, 2pi]^2",
            "kernel": kernel,
            "h_per_dx": float(h_per_dx),
            "seed": int(seed),
        },
    )
    return dataset
