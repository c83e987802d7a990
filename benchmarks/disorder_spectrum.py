"""Why the corrected Laplacian's implicit steps grow on disordered particles at small Δt.

    python benchmarks/disorder_spectrum.py                  # nx 12, seeds 0-2 (about a minute)
    python benchmarks/disorder_spectrum.py --nx 12 --seeds $(seq 0 29) --brief   # the growing cases among 30 (about 3 minutes)
    python benchmarks/disorder_spectrum.py --nx 12 20 --candidate   # and nx 20, the symmetric candidate too (about 14 minutes)
    python benchmarks/disorder_spectrum.py --build      # what the entropy rows cost the operators' build (2D N 40 000, 3D N 27 000)

The case of ``tests/solver/test_disorder_stability.py``: a periodic unit square, a lattice
perturbed by uniform noise of 0.3 dx per coordinate, Wendland C2 at h 0.75 dx, Re 0.01,
convection off. On such particles a flow model projects orthogonally (``projection`` auto:
u ← P u, P the orthogonal projector onto the null space of the consistent divergence D), so
the semi-discrete Stokes operator is P L P with L the corrected Laplacian of each velocity
component. Backward Euler's step (I - νΔt L)⁻¹ then P grows a mode of P L P whose eigenvalue
μ has Re μ > 0 whenever |1 - νΔt μ| < 1, that is at small Δt; a larger step damps it (von
Neumann's condition in matrix form, LeVeque 2007, section 10.5).

Two corrected Laplacians are compared: the plain Fatehi & Manzari (2011) rows
(``entropy_rows=False``), and the solver's, in which every row with a negative weight is
replaced by the positive quadratic-exact row of maximum entropy
(``solver/operators/_entropy_kernels.py``), on a support widened by 4/3, 5/3 or 2 where the
kernel's own holds too few neighbours for one (``CorrectedOperators``). Printed per case: the largest real part of
spec(P L P) and of its symmetric part, the participation ratio (1 / Σ pᵢ², pᵢ the
eigenvector's share on particle i: the number of particles it lives on), the L2 error of ∇²
on sin 2πx cos 2πy, and the spectral radius of the step M = P (I - νΔt L)⁻¹ (implicit1) and
P (I - ½νΔt L)⁻¹ (I + ½νΔt L) (implicit2) at Δt from 0.01 to 10 explicit viscous limits
0.1 h² Re, dense, with the model's mean-free viscous term; ``--brief`` prints one line per
case and the count of growing cases. ``--candidate`` also builds a Laplacian that is stable
by construction and prints the same for it: symmetric positive pair weights s_ij = s_ji ≥ 0
on a support of 2 × 2 dx, exact for quadratics at every particle (Σ_j s_ij (x_j - x_i) = 0,
Σ_j s_ij (x_j - x_i)⊗(x_j - x_i) = 2 V_i I), the weights of largest entropy relative to the
standard SPH weights (Arroyo & Ortiz 2006's maximum-entropy form, made symmetric), found by
Newton's method on the convex dual with one sparse direct solve per iteration. Its
L = V⁻¹(S - diag(S1)) is self-adjoint and negative semi-definite in Σ V|u|², so with equal
volumes P L P is symmetric negative semi-definite and every step is bounded; its cost is the
build (printed). The flow solver does not use it.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.linalg as la
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from solver.box import Box
from solver.kernels import KERNELS
from solver.operators import Stencil, make_operators
from solver.particles import make_particles

REYNOLDS = 0.01
H_PER_DX = 0.75
CANDIDATE_H_PER_DX = 2.0
FACTORS = (0.01, 0.1, 0.3, 1.0, 3.0, 10.0)


def projector(divergence: np.ndarray) -> np.ndarray:
    """The orthogonal projector onto the null space of ``divergence`` (dense)."""
    return np.eye(divergence.shape[1]) - divergence.T @ np.linalg.pinv(divergence @ divergence.T) @ divergence


def step_radius(laplacian: np.ndarray, project: np.ndarray, nu_dt: float, theta: float) -> float:
    """Spectral radius of the θ-scheme's viscous step followed by ``project``, the mean kept as the model keeps it."""
    n = laplacian.shape[0]
    identity, mean = np.eye(n), np.full((n, n), 1.0 / n)
    mean_free = laplacian - mean @ laplacian
    rhs = identity + (1.0 - theta) * nu_dt * mean_free
    helmholtz = la.solve(identity - theta * nu_dt * laplacian, rhs)
    helmholtz = helmholtz + mean @ rhs - mean @ helmholtz
    return float(np.abs(la.eigvals(project @ np.kron(np.eye(2), helmholtz))).max())


def symmetric_entropy_laplacian(points: np.ndarray, volume: np.ndarray, box: Box, h: float, iterations: int = 60) -> tuple[sp.csr_matrix, int]:
    """The candidate Laplacian of the module docstring and its Newton iterations."""
    stencil = Stencil.build(points, volume, box, h, KERNELS["wendland_c2"])
    pairs = stencil.neighbours
    n, dim = stencil.n_particles, stencil.dim
    rows = np.repeat(np.arange(n), np.diff(pairs.indptr))
    once = rows < pairs.indices
    i, j = rows[once], pairs.indices[once]
    d = -pairs.dx[once] / h  # x_j - x_i in units of h
    # the standard SPH Laplacian's pair weights V_i a_ij (symmetric for equal volumes), in units of h²
    prior = make_operators(stencil, "standard").laplacian_weights[once] * volume[i] * h * h
    quadratic = [(a, b) for a in range(dim) for b in range(a, dim)]
    width = dim + len(quadratic)
    moments_i = np.concatenate([d] + [(d[:, a] * d[:, b])[:, None] for a, b in quadratic], axis=1)
    moments_j = moments_i.copy()
    moments_j[:, :dim] *= -1.0
    target = np.zeros((n, width))
    for q, (a, b) in enumerate(quadratic):
        if a == b:
            target[:, dim + q] = 2.0 * volume
    target = target.ravel()
    constraint_rows = np.concatenate([i[:, None] * width + np.arange(width), j[:, None] * width + np.arange(width)])
    constraint_columns = np.concatenate([np.repeat(np.arange(i.shape[0])[:, None], width, 1)] * 2)
    constraints = sp.csr_matrix(
        (np.concatenate([moments_i, moments_j]).ravel(), (constraint_rows.ravel(), constraint_columns.ravel())),
        shape=(n * width, i.shape[0]),
    )
    transpose = constraints.T.tocsr()
    multipliers = np.zeros(n * width)
    scale = np.abs(target).max()
    for iteration in range(iterations):
        weights = prior * np.exp(transpose @ multipliers)
        gradient = target - constraints @ weights
        if np.abs(gradient).max() < 1e-12 * scale:
            break
        hessian = (constraints @ sp.diags(weights) @ transpose).tocsc()
        # the sum of every particle's first-moment rows vanishes identically: a null space of dim
        hessian = hessian + 1e-13 * hessian.diagonal().mean() * sp.identity(hessian.shape[0], format="csc")
        direction = spla.spsolve(hessian, gradient, permc_spec="MMD_AT_PLUS_A")
        dual = weights.sum() - target @ multipliers
        step = 1.0
        while step > 1e-10:
            trial = multipliers + step * direction
            if (prior * np.exp(np.minimum(transpose @ trial, 700.0))).sum() - target @ trial <= dual - 1e-4 * step * (gradient @ direction):
                break
            step *= 0.5
        multipliers = trial
    else:
        raise RuntimeError(f"the symmetric Laplacian's Newton iteration did not converge in {iterations} steps")
    weights = prior * np.exp(transpose @ multipliers) / (h * h)
    pair_matrix = sp.csr_matrix((np.concatenate([weights, weights]), (np.concatenate([i, j]), np.concatenate([j, i]))), shape=(n, n))
    laplacian = sp.diags(1.0 / volume) @ (pair_matrix - sp.diags(np.asarray(pair_matrix.sum(axis=1)).ravel()))
    return laplacian.tocsr(), iteration


def relative_error(laplacian: np.ndarray, points: np.ndarray) -> float:
    """L2 error of ∇²f for f = sin 2πx cos 2πy, relative to ∇²f."""
    k = 2.0 * np.pi
    f = np.sin(k * points[:, 0]) * np.cos(k * points[:, 1])
    return float(np.linalg.norm(laplacian @ f + 2.0 * k * k * f) / np.linalg.norm(2.0 * k * k * f))


def measure(laplacian: np.ndarray, project: np.ndarray, nu: float, limit: float, points: np.ndarray) -> dict:
    """The spectrum's growth, where its mode lives, the error of ∇², and the step's radii."""
    n = laplacian.shape[0]
    stokes = project @ np.kron(np.eye(2), laplacian) @ project
    eigenvalues, vectors = la.eig(stokes)
    top = int(np.argmax(eigenvalues.real))
    share = np.abs(vectors[:n, top]) ** 2 + np.abs(vectors[n:, top]) ** 2
    share /= share.sum()
    radii = {scheme: [step_radius(laplacian, project, nu * factor * limit, theta) for factor in FACTORS] for scheme, theta in (("implicit1", 1.0), ("implicit2", 0.5))}
    return {
        "growth": float(eigenvalues.real.max()),
        "scale": float(np.abs(eigenvalues).max()),
        "particles": float(1.0 / np.sum(share**2)),
        "symmetric": float(la.eigvalsh(0.5 * (stokes + stokes.T)).max()),
        "error": relative_error(laplacian, points),
        "radii": radii,
    }


def grows(measured: dict) -> bool:
    """Whether a step's radius exceeds 1 beyond rounding at some Δt."""
    return max(max(values) for values in measured["radii"].values()) > 1.0 + 1e-6


def report(name: str, measured: dict, brief: bool) -> None:
    radius = max(max(values) for values in measured["radii"].values())
    if brief:
        print(f"  {name}: max Re spec(PLP) {measured['growth']:10.3e}, largest ρ {radius:.4f}, ∇² L2 error {measured['error']:.3f}")
        return
    print(f"  {name}: max Re spec(PLP) {measured['growth']:10.3e} (on {measured['particles']:5.1f} particles), "
          f"max spec(sym PLP) {measured['symmetric']:10.3e}, ∇² L2 error {measured['error']:.3f}")
    for scheme, values in measured["radii"].items():
        print(f"    {scheme} ρ at " + ", ".join(f"{factor:g}: {value:.4f}" for factor, value in zip(FACTORS, values)))


def build_cost() -> None:
    """The corrected operators' build with and without entropy rows, 0.3 dx perturbation, medians of 5."""
    print("corrected operators' build, lattice perturbed by 0.3 dx (medians of 5, after a compiling build)")
    print(f"  {'case':22s} {'entropy rows':>12s} {'widened':>8s} {'with':>9s} {'without':>9s} {'ratio':>6s}")
    for dim, nx in ((2, 200), (3, 30)):
        box = Box.periodic_cube(1.0, dim)
        particles = make_particles("perturbed", box, nx, noise=0.3, seed=0)
        for h_per_dx in (0.75, 1.0, 1.6):
            stencil = Stencil.build(particles.points, particles.volume, box, h_per_dx * particles.spacing, KERNELS["wendland_c2"])
            times = {}
            for entropy_rows in (True, False):
                operators = make_operators(stencil, "corrected", entropy_rows=entropy_rows)
                samples = []
                for _ in range(5):
                    start = time.perf_counter()
                    make_operators(stencil, "corrected", entropy_rows=entropy_rows)
                    samples.append(time.perf_counter() - start)
                times[entropy_rows] = float(np.median(samples))
                if entropy_rows:
                    replaced, widened = operators.n_laplacian_entropy, operators.n_laplacian_widened
            case = f"{dim}D N {stencil.n_particles}, h {h_per_dx:g} dx"
            print(f"  {case:22s} {replaced:12d} {widened:8d} {times[True]:8.3f}s {times[False]:8.3f}s {times[True] / times[False]:6.2f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, nargs="+", default=[12])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--h-per-dx", type=float, default=H_PER_DX)
    parser.add_argument("--brief", action="store_true", help="one line per operator and case, and the growing cases counted")
    parser.add_argument("--candidate", action="store_true", help="also the symmetric maximum-entropy Laplacian on 2 dx")
    parser.add_argument("--build", action="store_true", help="only the entropy rows' cost in the operators' build")
    arguments = parser.parse_args()
    if arguments.build:
        build_cost()
        return
    box = Box.periodic_cube(1.0, 2)
    nu = 1.0 / REYNOLDS
    growing = {"Fatehi-Manzari": 0, "solver": 0}
    errors = {"Fatehi-Manzari": [], "solver": []}
    cases = 0
    for nx in arguments.nx:
        limit = 0.1 * (arguments.h_per_dx / nx) ** 2 / nu
        for seed in arguments.seeds:
            cases += 1
            particles = make_particles("perturbed", box, nx, noise=0.3, seed=seed)
            stencil = Stencil.build(particles.points, particles.volume, box, arguments.h_per_dx * particles.spacing, KERNELS["wendland_c2"])
            plain = make_operators(stencil, "corrected", entropy_rows=False)
            operators = make_operators(stencil, "corrected")
            project = projector(operators.divergence_matrix().toarray())
            print(f"nx {nx}, seed {seed}, h {arguments.h_per_dx:g} dx: {operators.n_laplacian_entropy} entropy rows "
                  f"({operators.n_laplacian_widened} on a widened support), {operators.n_laplacian_negative} rows keep a negative weight "
                  f"(ρ at Δt in explicit viscous limits):")
            for name, laplacian in (("Fatehi-Manzari", plain), ("solver", operators)):
                measured = measure(laplacian.laplacian_matrix().toarray(), project, nu, limit, particles.points)
                growing[name] += grows(measured)
                errors[name].append(measured["error"])
                report(f"{name} rows", measured, arguments.brief)
            if arguments.candidate:
                start = time.perf_counter()
                candidate, iterations = symmetric_entropy_laplacian(particles.points, particles.volume, box, CANDIDATE_H_PER_DX * particles.spacing)
                built = time.perf_counter() - start
                measured = measure(candidate.toarray(), project, nu, limit, particles.points)
                report(f"symmetric, h 2 dx (built in {built:.2f} s, {iterations} Newton steps)", measured, arguments.brief)
    for name in growing:
        print(f"{name} rows: {growing[name]} of {cases} cases grow at some Δt; ∇² L2 error median {np.median(errors[name]):.3f}, "
              f"largest {np.max(errors[name]):.3f}")


if __name__ == "__main__":
    main()
