"""Benchmark of a transport step: its cost in products with the transport matrix.

    python benchmarks/transport.py                          # 64 x 1563 slit (1.0e5 fluid particles)
    python benchmarks/transport.py --across 32 --steps 10   # a smaller one

The slit of ``slit_dispersion``: gap 1, periodic along x, plane Poiseuille flow in the frame
moving with its mean speed, Pe 30, both walls reactive (Da 1, so the matrix is not
symmetric and the solves are BiCGSTAB). For each registered scheme and each time step the
table gives the preconditioner that :meth:`TransportModel.step_solver` picked (Jacobi while
the Gershgorin spread 1 + θΔt max Σ|K|/V is at most 100, classical AMG beyond), the median
Krylov iterations of a step, the median step time and the median time of one product K c with
the transport matrix, and their ratio: the step's cost in SpMV. The solver is built (and its
hierarchy set up) before the timed steps: the particles do not move, so a run builds it once.
Times are medians after one warm-up step, with one BLAS thread (as ``run_scene``); on a
shared machine they vary by some 10 %.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np
from _timing import median_time
from threadpoolctl import threadpool_limits

from ekflow.scenes.geometry import wall_layers, walled_lattice
from ekflow.scenes.slit_dispersion import poiseuille_profile
from solver.kernels import KERNELS
from solver.operators import Stencil
from solver.transport import REACTIVE, TRANSPORT_SCHEMES, TransportModel, box_boundaries, step


def slit_model(across: int, along: int, peclet: float) -> tuple[TransportModel, np.ndarray]:
    kernel = KERNELS["wendland_c2"]
    dx = 1.0 / across
    lattice = walled_lattice((along, across), dx, (False, True), wall_layers(kernel.support * 1.3))
    wall_velocity = np.zeros_like(lattice.points)
    wall_velocity[:, 0] = -1.0
    faces = {(1, -1): REACTIVE, (1, 1): REACTIVE}
    boundaries = box_boundaries(lattice.points, np.zeros(2), np.array([along * dx, 1.0]), faces, mirror=lattice.mirror, damkohler=1.0, wall_velocity=wall_velocity)
    stencil = Stencil.build(lattice.points, np.full(lattice.points.shape[0], dx * dx), lattice.box, 1.3 * dx, kernel)
    x, y = lattice.points[boundaries.fluid].T
    velocity = np.column_stack([poiseuille_profile(y) - 1.0, np.zeros_like(y)])
    c = np.exp(-((x - 0.5 * along * dx) ** 2) / 2.0)
    return TransportModel(stencil, boundaries, peclet, velocity), c


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--across", type=int, default=64, help="particles across the gap")
    parser.add_argument("--particles", type=float, default=1e5, help="fluid particles (sets the length)")
    parser.add_argument("--steps", type=int, default=20, help="timed steps per case")
    parser.add_argument("--dt", type=str, default="0.01,0.05,0.5", help="time steps (units h/U), comma separated")
    parser.add_argument("--pe", type=float, default=30.0)
    arguments = parser.parse_args()
    along = math.ceil(arguments.particles / arguments.across)
    start = time.perf_counter()
    model, c0 = slit_model(arguments.across, along, arguments.pe)
    setup = time.perf_counter() - start
    spmv = median_time(lambda: model.matrix @ c0, 50)
    print(f"slit {arguments.across} x {along}: {model.n_fluid} fluid particles, {model.matrix.nnz / model.n_fluid:.1f} entries a row, assembly {setup:.2f} s, SpMV {1e3 * spmv:.3f} ms")
    print(f"{'scheme':<16}{'dt':>7}{'precond':>12}{'iter/step':>11}{'step ms':>10}{'SpMV/step':>11}")
    for name in TRANSPORT_SCHEMES:
        for dt in (float(value) for value in arguments.dt.split(",")):
            solver = model.step_solver(TRANSPORT_SCHEMES[name].theta, dt)
            c, _ = step(model, c0, dt, name)  # warm-up: builds the hierarchy
            times, iterations = [], []
            for _ in range(arguments.steps):
                begin = time.perf_counter()
                c, info = step(model, c, dt, name)
                times.append(time.perf_counter() - begin)
                iterations.append(info.iterations)
            step_time = statistics.median(times)
            print(f"{name:<16}{dt:>7g}{solver.preconditioner:>12}{statistics.median(iterations):>11g}{1e3 * step_time:>10.2f}{step_time / spmv:>11.1f}")


if __name__ == "__main__":
    # one BLAS thread, as run_scene: the Krylov dots of 1e5 numbers were 20 times slower threaded
    with threadpool_limits(limits=1, user_api="blas"):
        main()
