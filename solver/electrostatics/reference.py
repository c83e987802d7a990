"""Accurate 1-D Poisson–Boltzmann solutions: the planar wall and the symmetric slit.

Planar wall (nonlinear model, semi-infinite electrolyte): ψ = 4 artanh(tanh(ζ/4) e^{-κx}).

Slit of half-width H with both walls at ζ, any model: ψ'' = κ² f(ψ), ψ(±H) = ζ, ψ'(0) = 0.
The first integral, ψ'² = 2κ² (G(ψ) - G(s)) with s = ψ(0), gives the distance from the centre
as a quadrature. With ψ = s cosh w (s > 0 for ζ > 0; f is odd, so ζ < 0 is the mirror image),

    y(w) = (1/κ) ∫_0^w s sinh ω / √(2 (G(s cosh ω) - G(s))) dω,

whose integrand is smooth, 1 for Debye–Hückel and bounded by about 1 otherwise, whatever the
size of s (s ≈ 8 tanh(ζ/4) e^{-κH} can be 1e-43 at κH = 100). s solves y(arccosh(ζ/s)) = H
(Brent on log s); ψ at given y inverts y(w) by safeguarded Newton on a composite
Gauss–Legendre table. The result agrees with Debye–Hückel's ζ cosh(κy)/cosh(κH) to 1e-13.
The half slit is also a wall at ζ facing an insulating wall at distance H.
"""

from __future__ import annotations

import math

import numpy as np

from solver.electrostatics.models import PBModel, make_model

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(10)


def gouy_chapman(x: np.ndarray, zeta: float, kappa: float) -> np.ndarray:
    """ψ = 4 artanh(tanh(ζ/4) e^{-κx}) at distances x ≥ 0 from a plane at potential ζ."""
    return 4.0 * np.arctanh(math.tanh(0.25 * zeta) * np.exp(-kappa * np.asarray(x, dtype=np.float64)))


def _integrand(model: PBModel, s: float, w: np.ndarray) -> np.ndarray:
    # near w = 0 both the numerator and the root vanish; the limit is √(s / f(s)) (1 + O(w²))
    small = w < 1e-7
    safe = np.where(small, 1.0, w)
    delta = 2.0 * s * np.sinh(0.5 * safe) ** 2  # s cosh w - s
    value = s * np.sinh(safe) / np.sqrt(2.0 * model.energy_difference(s, delta))
    return np.where(small, math.sqrt(s / float(model.f(np.float64(s)))), value)


def _gauss(model: PBModel, s: float, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """∫_a^b of the integrand, one 10-point Gauss–Legendre rule per interval."""
    half, middle = 0.5 * (b - a), 0.5 * (b + a)
    nodes = middle[:, None] + half[:, None] * _NODES[None, :]
    return half * (_integrand(model, s, nodes) @ _WEIGHTS)


def _table(model: PBModel, s: float, zeta: float, kappa: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes w_k on [0, arccosh(ζ/s)] and the distances y(w_k) from the centre."""
    top = math.acosh(zeta / s)
    n = max(64, math.ceil(top / 0.02))
    w = np.linspace(0.0, top, n + 1)
    y = np.concatenate([[0.0], np.cumsum(_gauss(model, s, w[:-1], w[1:]))]) / kappa
    return w, y


def _centre_potential(model: PBModel, zeta: float, kappa: float, half_width: float) -> float:
    def excess(log_s: float) -> float:
        return _table(model, math.exp(log_s), zeta, kappa)[1][-1] - half_width

    high = math.log(zeta) - 1e-9
    low = math.log(zeta) - kappa * half_width - 5.0
    while excess(low) <= 0.0:
        low -= 10.0
        if low < math.log(1e-300):
            raise ValueError("slit too wide for the centre potential to be represented (κH too large)")
    from scipy.optimize import brentq  # on use: `ekflow run` imports this module, not its runs (docs/performance.md, "Start-up")

    return math.exp(brentq(excess, low, high, xtol=1e-15, rtol=4 * np.finfo(float).eps))


def slit_potential(
    y: np.ndarray, zeta: float, kappa: float, half_width: float = 1.0, model: str | PBModel = "nonlinear", nu: float = 0.0
) -> np.ndarray:
    """ψ at distances |y| ≤ H from the centre of a slit with walls at ±H, both at ζ.

    Parameters
    ----------
    y
        Positions across the slit, measured from its centre (values beyond ±H give ζ).
    zeta, kappa, half_width
        Wall potential, κ and H.
    model, nu
        The charge model (a name in ``PB_MODELS`` or a :class:`PBModel`).
    """
    model = make_model(model, nu) if isinstance(model, str) else model
    distance = np.abs(np.asarray(y, dtype=np.float64))
    if zeta == 0.0:
        return np.zeros_like(distance)
    if zeta < 0.0:  # f is odd
        return -slit_potential(y, -zeta, kappa, half_width, model)
    s = _centre_potential(model, float(zeta), float(kappa), float(half_width))
    w_nodes, y_nodes = _table(model, s, zeta, kappa)
    target = np.clip(distance, 0.0, half_width)
    k = np.clip(np.searchsorted(y_nodes, target, side="right") - 1, 0, w_nodes.size - 2)
    start = w_nodes[k]
    low, high = start, w_nodes[k + 1]
    span = np.maximum(y_nodes[k + 1] - y_nodes[k], 1e-300)
    w = low + (high - low) * np.clip((target - y_nodes[k]) / span, 0.0, 1.0)
    for _ in range(60):
        # safeguarded Newton on y(w) = target inside [w_k, w_{k+1}], dy/dw = integrand / κ
        value = y_nodes[k] + _gauss(model, s, start, w) / kappa
        above = value > target
        high = np.where(above, w, high)
        low = np.where(above, low, w)
        slope = _integrand(model, s, np.maximum(w, 1e-300)) / kappa
        newton = w - (value - target) / np.maximum(slope, 1e-300)
        inside = (newton > low) & (newton < high)
        new = np.where(inside, newton, 0.5 * (low + high))
        if np.all(np.abs(new - w) <= 1e-15 * np.maximum(1.0, w)):
            w = new
            break
        w = new
    psi = s * np.cosh(w)
    return np.where(distance >= half_width, zeta, np.minimum(psi, zeta))
