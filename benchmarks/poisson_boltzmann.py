"""Benchmark of the Poisson–Boltzmann solver against one linear Poisson solve.

    python benchmarks/poisson_boltzmann.py            # N ≈ 1e5 particles
    python benchmarks/poisson_boltzmann.py --small    # N ≈ 2.5e4

A slit -1 < y < 1 between walls at ζ = 10 (κ = 10), periodic along x, electrolyte particles
jittered by 0.1 dx (so the corrected Laplacian is not symmetric: BiCGSTAB). Times:

1. one linear Poisson solve ∇²φ = ρ with the same matrix L (Dirichlet walls), the same
   Krylov method, classical AMG and tolerance 1e-10, hierarchy set-up included: the unit;
2. one cold PB solve (Gouy–Chapman guess) to ‖F‖/s ≤ 1e-10: goal ≤ 8 units;
3. warm-started re-solves from that solution after ζ → 1.01 ζ, and after moving the
   electrolyte particles by another 0.02 dx: goal ≤ 2 units;
4. the share of one coupled step spent in PB: a warm PB re-solve (particles moved) against
   one ``implicit1`` flow step on the same particles with the electro-osmotic force (no-slip
   walls, hierarchies already built), as a Lagrangian run would do every step. The fixed-particle
   scenes solve PB once per run, so there its share is one cold solve against the whole run.

Assembly (stencil, operators, matrix) is the same for all and not timed. Each figure is the
best of ``--repeat`` runs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from solver.box import Box
from solver.electrostatics import ChargedSurfaces, PoissonBoltzmann
from solver.flow import TIME_SCHEMES, FlowModel, FlowState, Walls
from solver.linalg import LinearSolver
from solver.operators import Stencil

ZETA, KAPPA = 10.0, 10.0


def slit(nx: int, noise: float, seed: int, layers: int = 2):
    """Points, box and surfaces of the slit with nx particles across the half-width, 2nx along x."""
    dx = 1.0 / nx
    n_x, n_y = 2 * nx, 2 * nx
    i, j = np.meshgrid(np.arange(n_x), np.arange(-layers, n_y + layers), indexing="ij")
    i, j = i.ravel(), j.ravel()
    points = np.stack([(i + 0.5) * dx, (j + 0.5) * dx - 1.0], axis=1)
    electrolyte = (j >= 0) & (j < n_y)
    rng = np.random.default_rng(seed)
    points[electrolyte] += rng.uniform(-noise, noise, (int(electrolyte.sum()), 2)) * dx
    y = points[:, 1]
    distance = np.where(electrolyte, 1.0 - np.abs(y), np.abs(y) - 1.0)
    box = Box((0.0, -1.0 - layers * dx), (n_x * dx, 1.0 + layers * dx), (True, False))
    return points, box, dx, ChargedSurfaces(electrolyte, distance, np.full(y.size, ZETA), ~electrolyte)


def best(function, repeat: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return min(times), result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--small", action="store_true", help="N ≈ 2.5e4 instead of 1e5")
    parser.add_argument("--repeat", type=int, default=3)
    arguments = parser.parse_args()
    nx = 79 if arguments.small else 158
    points, box, dx, surfaces = slit(nx, 0.1, seed=1)
    stencil = Stencil.build(points, np.full(points.shape[0], dx * dx), box, dx, "wendland_c2")
    pb = PoissonBoltzmann(stencil, KAPPA, surfaces)
    n = pb.n_electrolyte
    print(f"PB slit, zeta {ZETA:g}, kappa {KAPPA:g}: N = {points.shape[0]} particles ({n} electrolyte), Krylov {pb.method} + ruge_stuben")

    rhs = -pb.charge_density(pb.initial_guess())

    def poisson():
        solver = LinearSolver(pb.method, pb.preconditioner, rtol=1e-10, maxiter=1000)
        solver.set_matrix(pb.laplacian)
        return solver.solve(rhs - pb.boundary_part)[1]

    unit, linear = best(poisson, arguments.repeat)

    def cold():
        fresh = PoissonBoltzmann(stencil, KAPPA, surfaces, operators=pb.operators)
        return fresh.solve()

    cold_time, (psi, cold_info) = best(cold, arguments.repeat)
    nudged = ChargedSurfaces(surfaces.electrolyte, surfaces.surface_distance, 1.01 * surfaces.zeta, surfaces.charged)
    pb_nudged = PoissonBoltzmann(stencil, KAPPA, nudged, operators=pb.operators)
    warm_zeta, (_, zeta_info) = best(lambda: PoissonBoltzmann(stencil, KAPPA, nudged, operators=pb_nudged.operators).solve(guess=psi), arguments.repeat)
    moved_points, _, _, _ = slit(nx, 0.1, seed=1)
    moved_points[surfaces.electrolyte] += np.random.default_rng(2).uniform(-0.02, 0.02, (n, 2)) * dx
    moved = Stencil.build(moved_points, np.full(points.shape[0], dx * dx), box, dx, "wendland_c2")
    pb_moved = PoissonBoltzmann(moved, KAPPA, surfaces)
    warm_moved, (_, moved_info) = best(lambda: PoissonBoltzmann(moved, KAPPA, surfaces, operators=pb_moved.operators).solve(guess=psi), arguments.repeat)

    print(f"{'solve':<34}{'time [s]':>10}{'units':>8}{'Newton':>8}{'Krylov':>8}{'AMG builds':>12}{'converged':>11}")
    print(f"{'linear Poisson (the unit)':<34}{unit:>10.3f}{1.0:>8.2f}{'-':>8}{linear.iterations:>8}{1:>12}{str(linear.converged):>11}")
    for name, seconds, info in (
        ("PB cold (Gouy-Chapman guess)", cold_time, cold_info),
        ("PB warm, zeta x 1.01", warm_zeta, zeta_info),
        ("PB warm, particles moved 0.02 dx", warm_moved, moved_info),
    ):
        print(
            f"{name:<34}{seconds:>10.3f}{seconds / unit:>8.2f}{info.iterations:>8}{info.linear_iterations:>8}"
            f"{info.hierarchy_builds:>12}{str(info.converged):>11}"
        )
    print("goals: cold <= 8 units, warm <= 2 units")

    force = np.zeros((n, 2))
    force[:, 0] = pb.charge_density(psi)  # E = Re = 1: f_ek = E rho_e / Re along x
    walls = Walls(surfaces.electrolyte, surfaces.surface_distance, np.zeros_like(points))
    model = FlowModel(stencil, 1.0, "corrected", lambda t: force, walls)
    scheme, state, dt = TIME_SCHEMES["implicit1"], FlowState(np.zeros((n, 2)), np.zeros(n)), 0.25 * dx
    state, _ = scheme.step(model, state, dt)  # builds the hierarchies

    def flow_step():
        return scheme.step(model, state, dt)

    step_time, _ = best(flow_step, arguments.repeat)
    share = warm_moved / (warm_moved + step_time)
    print(f"one implicit1 flow step {step_time:.3f} s; warm PB re-solve {warm_moved:.3f} s: PB share of a coupled step {share:.0%}")


if __name__ == "__main__":
    main()
