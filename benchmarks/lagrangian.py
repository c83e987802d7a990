"""Benchmark of the Lagrangian ISPH frame (moving particles, shifting, rebuilt operators).

    python benchmarks/lagrangian.py                 # Taylor–Green nx = 50 and the step cost at nx = 100
    python benchmarks/lagrangian.py --nx 200        # the step cost at N = 40 000
    python benchmarks/lagrangian.py --skip-case     # the step cost only
    python benchmarks/lagrangian.py --sweep         # the robustness sweep of the defaults (nx 16 to 128, the 0.3 dx start)
    python benchmarks/lagrangian.py --sweep nx128 noise0.3   # some of its cases

1. Taylor–Green, Re = 100, nx = 50, t_end = 2, implicit2, corrected, lagrangian, every other
   parameter the scene's default (h 1.5 dx, dt 0.15 h = 0.0045): wall time and speed L1
   error, beside PySPH's ISPH with shifting on the same case. With PySPH installed
   (``pip install -e ".[peer]"``) it runs in this same run (its example
   ``pysph.examples.taylor_green --scheme isph --shift-freq 1``, after a small run that
   compiles its kernels; ``_pysph.py`` says how); without it, PySPH 1.0b2's figure measured
   once on the development machine (0.030 in 10.7 s) is printed and labelled as stored.
   The goal is 10× PySPH's accuracy (an error ≤ 3.0e-3) in no more than its time; measured
   (docs/validation.md): 2.02e-3 in 11.5 s beside PySPH's 0.0303 in 16.1 s, in the same run.
``--sweep``: the robustness sweep instead, the same case at the scene's defaults for nx 16, 32,
   50, 64, 100, 128 and from the lattice perturbed by 0.3 dx (``noise`` 0.3, nx 50): status,
   h, dt, steps, error and wall time of each (docs/validation.md has the measured table).
2. The cost of one Lagrangian implicit2 step (neighbour search, operators and matrices on the
   new configuration, two Helmholtz solves, one Poisson solve, shifting and the Taylor
   corrections) in units of one sparse matrix-vector product with that step's own Laplacian,
   both measured in the same run: the median step over ``--steps`` steps after a warm-up
   (which compiles and builds the first hierarchies), divided by the median product (the
   last 10 of 20 timed after every step, with the Laplacian of the first measured step).
   The goal is at most 300.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import _pysph
from _timing import median_time

from ekflow.scenes import SCENES, run_scene
from ekflow.scenes.taylor_green import DEFAULT_H_PER_DX, LAGRANGIAN_DT_PER_H, exact_solution
from solver.box import Box
from solver.flow.lagrangian import LagrangianFrame
from solver.particles import make_particles

PYSPH_ISPH = (0.030, 10.7)
GOAL_SPMV = 300


#: The Taylor–Green case of the comparison: every other parameter is the scene's default.
CASE = {"nx": 50, "Re": 100, "t_end": 2.0, "scheme": "implicit2", "operators": "corrected", "frame": "lagrangian"}
#: The robustness sweep: the case at other resolutions and from the 0.3 dx perturbed start.
SWEEP = {f"nx{nx}": {"nx": nx} for nx in (16, 32, 50, 64, 100, 128)} | {"noise0.3": {"noise": 0.3}}


def taylor_green_case() -> None:
    dataset, _ = run_scene("taylor_green", CASE)
    error, wall = float(dataset["speed_l1_error"]), float(dataset["wall_time"])
    print("Taylor-Green 2D, Re 100, nx 50, t_end 2 (implicit2, corrected, lagrangian with shifting):")
    print(f"  ekflow: speed L1 error {error:.2e} in {wall:.1f} s ({int(dataset['n_steps'])} steps)")
    if _pysph.installed():
        _pysph.print_comparison("ISPH with shifting", error, wall)
        return
    print("  PySPH is not installed (pip install -e '.[peer]' to measure it in the same run); stored figure:")
    print(f"  PySPH ISPH with shifting (stored figure, not measured in this run): {PYSPH_ISPH[0]:.3f} in {PYSPH_ISPH[1]:.1f} s"
          f" -> against it ekflow is {PYSPH_ISPH[0] / error:.1f}x as accurate in {wall / PYSPH_ISPH[1]:.2f}x the time")


def sweep(cases: list[str]) -> None:
    """The case at the scene's defaults for each of ``cases`` (names in :data:`SWEEP`; all when empty): status, error, time."""
    unknown = [name for name in cases if name not in SWEEP]
    if unknown:
        raise SystemExit(f"unknown sweep cases {unknown}; choose from {', '.join(SWEEP)}")
    print("Taylor-Green Lagrangian defaults (Re 100, t_end 2, implicit2, corrected): robustness sweep")
    print(f"  {'case':<10} {'status':<9} {'h/dx':>5} {'dt':>9} {'steps':>6} {'speed L1 error':>15} {'wall s':>8}  reason")
    for name in cases or list(SWEEP):
        parameters = {**CASE, **SWEEP[name]}
        dataset, result = run_scene("taylor_green", parameters)
        error = float(dataset["speed_l1_error"]) if "speed_l1_error" in dataset else float("nan")
        h_per_dx = SCENES["taylor_green"].resolve(parameters)["h_per_dx"]
        print(f"  {name:<10} {result.status:<9} {h_per_dx:>5.2f} {float(dataset['dt']):>9.3e} {int(dataset['n_steps']):>6} "
              f"{error:>15.3e} {float(dataset['wall_time']):>8.1f}  {result.reason}", flush=True)


def warm_product_time(product) -> float:
    """Median time of the last 10 of 20 calls: the matrix back in cache after a step evicted it."""
    times = []
    for _ in range(20):
        start = time.perf_counter()
        product()
        times.append(time.perf_counter() - start)
    return float(np.median(times[10:]))


def step_cost(nx: int, steps: int, warmup: int) -> None:
    box = Box.periodic_cube(1.0, 2)
    particles = make_particles("cartesian", box, nx)
    h = DEFAULT_H_PER_DX["lagrangian"] * particles.spacing
    frame = LagrangianFrame(box, particles.volume, h, "wendland_c2", 100.0, "corrected")
    velocity, pressure = exact_solution(particles.points, 0.0, 100.0)
    state = frame.start(particles.points, velocity, pressure)
    dt = LAGRANGIAN_DT_PER_H * h
    # the lattice is symmetric: let the particles move off it before measuring
    for _ in range(warmup):
        state, _ = frame.step("implicit2", state, dt)
    model = frame.model(state.positions)
    laplacian = model.pressure_laplacian
    vector = np.random.default_rng(0).normal(size=laplacian.shape[0])
    # the products are timed between the steps, so that both see the same (shared) machine
    times, iterations, products = [], [], []
    for _ in range(steps):
        start = time.perf_counter()
        state, info = frame.step("implicit2", state, dt)
        times.append(time.perf_counter() - start)
        iterations.append((info.helmholtz_iterations, info.poisson_iterations))
        products.append(warm_product_time(lambda: laplacian @ vector))
    spmv = float(np.median(products))
    build = median_time(lambda: frame.model(state.positions), 5)
    step = float(np.median(times))
    helmholtz, poisson = np.median(np.asarray(iterations), axis=0)
    print(f"Lagrangian implicit2 step, N = {laplacian.shape[0]}, {model.mean_neighbours:.1f} neighbours, "
          f"nnz(L) = {laplacian.nnz}, after {warmup} warm-up steps:")
    print(f"  one SpMV with the step's Laplacian: {spmv * 1e6:.0f} us")
    print(f"  one step (median of {steps}): {step * 1e3:.1f} ms = {step / spmv:.0f} SpMV (goal <= {GOAL_SPMV}); "
          f"best {min(times) / spmv:.0f} SpMV")
    print(f"    of which the rebuild (neighbours, operators, matrices): {build * 1e3:.1f} ms = {build / spmv:.0f} SpMV")
    print(f"    median iterations per step: Helmholtz {helmholtz:.0f} (both components), Poisson {poisson:.0f}; "
          f"pressure hierarchies built {frame.pressure_solver.n_builds} times in {warmup + steps} steps")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=100, help="particles across the unit square for the step cost")
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--skip-case", action="store_true", help="skip the nx = 50, t_end = 2 Taylor-Green run")
    parser.add_argument("--sweep", nargs="*", metavar="CASE", default=None,
                        help=f"only the robustness sweep of the defaults: the named cases ({', '.join(SWEEP)}), all when none are named")
    arguments = parser.parse_args()
    if arguments.sweep is not None:
        sweep(arguments.sweep)
        return
    if not arguments.skip_case:
        taylor_green_case()
    step_cost(arguments.nx, arguments.steps, arguments.warmup)


if __name__ == "__main__":
    main()
