"""Charge models of the Poisson–Boltzmann equation ∇²ψ = κ² f(ψ), registered by name.

Every model's f is odd and strictly increasing, so the problem has a unique solution that
obeys the maximum principle and is the minimiser of the convex energy
∫ ½|∇ψ|² + κ² G(ψ), G' = f, G(0) = 0. G is also the osmotic pressure of the double layer in
units of κ² (the EDL's force -ρ_e ∇ψ = κ² f(ψ) ∇ψ = κ² ∇G(ψ)).

- ``nonlinear``: f = sinh ψ, G = cosh ψ - 1 (point ions, Gouy–Chapman);
- ``debye_huckel``: f = ψ, G = ψ²/2 (linearised);
- ``bikerman``: f = sinh ψ / (1 + 2ν sinh²(ψ/2)), G = ln(1 + 2ν sinh²(ψ/2)) / ν (finite ion
  size, Bikerman 1942; Kilic, Bazant & Ajdari 2007), ν the bulk packing fraction of the ions.
  ν = 0 is ``nonlinear``. f stays increasing only for ν ≤ 1 (f' ∝ (1 - ν) cosh ψ + ν), which
  is also the physical range of a packing fraction, so 0 ≤ ν ≤ 1 is enforced.

All functions are written so that |ψ| ≤ 40 neither overflows nor loses precision
(sinh 40 ≈ 1.2e17).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from solver.registry import Registry


@dataclass(frozen=True)
class PBModel:
    """One charge model; ``f``, ``df`` and ``energy`` act elementwise on arrays.

    Attributes
    ----------
    name
        The registered name.
    nu
        The Bikerman packing fraction (0 for the other models).
    """

    name: str
    nu: float = 0.0

    def __post_init__(self) -> None:
        """Check the parameters (subclasses that have any)."""

    def f(self, psi: np.ndarray) -> np.ndarray:
        """f(ψ), the charge density is -κ² f(ψ)."""
        raise NotImplementedError

    def df(self, psi: np.ndarray) -> np.ndarray:
        """f'(ψ) > 0."""
        raise NotImplementedError

    def energy(self, psi: np.ndarray) -> np.ndarray:
        """G(ψ) = ∫_0^ψ f ≥ 0."""
        raise NotImplementedError

    def energy_difference(self, b: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """G(b + δ) - G(b), accurate for small δ (used by the 1-D references)."""
        raise NotImplementedError


class Nonlinear(PBModel):
    """f = sinh ψ."""

    def f(self, psi):
        return np.sinh(psi)

    def df(self, psi):
        return np.cosh(psi)

    def energy(self, psi):
        # cosh ψ - 1 = 2 sinh²(ψ/2) keeps small ψ accurate
        return 2.0 * np.sinh(0.5 * psi) ** 2

    def energy_difference(self, b, delta):
        # cosh(b + δ) - cosh b = 2 sinh(b + δ/2) sinh(δ/2): no cancellation
        return 2.0 * np.sinh(b + 0.5 * delta) * np.sinh(0.5 * delta)


class DebyeHuckel(PBModel):
    """f = ψ."""

    def f(self, psi):
        return np.asarray(psi, dtype=np.float64).copy()

    def df(self, psi):
        return np.ones_like(np.asarray(psi, dtype=np.float64))

    def energy(self, psi):
        return 0.5 * np.asarray(psi) ** 2

    def energy_difference(self, b, delta):
        return delta * (b + 0.5 * delta)


class Bikerman(PBModel):
    """f = sinh ψ / (1 + ν (cosh ψ - 1)), the same as sinh ψ / (1 + 2ν sinh²(ψ/2))."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.nu) and 0.0 <= self.nu <= 1.0):
            raise ValueError(f"nu must be a packing fraction in [0, 1], got {self.nu!r}")

    def _denominator(self, psi):
        return 1.0 + 2.0 * self.nu * np.sinh(0.5 * psi) ** 2

    def f(self, psi):
        return np.sinh(psi) / self._denominator(psi)

    def df(self, psi):
        # d/dψ [sinh/(1 + ν(cosh - 1))] = ((1 - ν) cosh ψ + ν) / denominator²
        return ((1.0 - self.nu) * np.cosh(psi) + self.nu) / self._denominator(psi) ** 2

    def energy(self, psi):
        q = 2.0 * np.sinh(0.5 * psi) ** 2
        if self.nu == 0.0:
            return q
        return np.log1p(self.nu * q) / self.nu

    def energy_difference(self, b, delta):
        # G(b + δ) - G(b) = log1p(ν Δq / (1 + ν q_b)) / ν with Δq = cosh(b + δ) - cosh b
        dq = 2.0 * np.sinh(b + 0.5 * delta) * np.sinh(0.5 * delta)
        if self.nu == 0.0:
            return dq
        qb = 2.0 * np.sinh(0.5 * b) ** 2
        return np.log1p(self.nu * dq / (1.0 + self.nu * qb)) / self.nu


PB_MODELS: Registry[type[PBModel]] = Registry("PB model")
PB_MODELS.add("nonlinear", Nonlinear)
PB_MODELS.add("debye_huckel", DebyeHuckel)
PB_MODELS.add("bikerman", Bikerman)


def make_model(name: str, nu: float = 0.0) -> PBModel:
    """The registered model ``name``; ``nu`` is used by ``bikerman`` only.

    Raises
    ------
    UnknownNameError
        ``name`` is not registered (the message lists the models).
    ValueError
        ``nu`` outside [0, 1] for ``bikerman``.
    """
    cls = PB_MODELS[name]
    return cls(name, float(nu) if cls is Bikerman else 0.0)
