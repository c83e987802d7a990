"""Cost of a li_air_discharge step, with and without a change of kinds.

    python benchmarks/discharge.py                  # 2D generated cathode, 128 voxels a side (11 k fluid particles)
    python benchmarks/discharge.py --size 64 --E 0  # smaller, no electro-osmotic flow
    python benchmarks/discharge.py --dim 3 --size 24

Prints, in units of one SpMV with the O₂ transport matrix (timed in the same process):

- a step without a change of kinds: the transport step, the deposition and the check for
  full voxels (median over steps);
- the rebuild after one voxel turns to deposit (under 1 % of the particles change): new
  phases, distances and mirrors, the boundary assembly, PB from the last ψ on the kept
  hierarchy, the transport matrices on the kept factorisation or hierarchy, the flow kept
  (``flow_update``), on the stencil and pair weights kept from the start; then the first
  steps after it (the kept preconditioner on the new matrix);
- the same rebuild with the flow solved again (``flow_update`` 0; only with a field ``E``);
- a full build of the same: the neighbour search and the pair weights too;

and the rebuilds over the full build, medians over ``--conversions`` voxels converted one
after another. Last, what decides the step solver by dimension
(:data:`solver.transport.model.DIRECT_MAX_DIM`): the sparse LU of the step matrix (its fill
and one solve) against one AMG-preconditioned solve of it, in the same unit.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from _timing import median_time


def main() -> None:
    import ekflow.scenes  # noqa: F401 (registers the scenes)
    from ekflow.scenes.li_air_discharge import Discharge
    from ekflow.scenes.random_electrode import electrode_image
    from ekflow.scenes.scene import SCENES as REGISTRY
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from solver.flow.model import HELMHOLTZ_AMG_OPTIONS
    from solver.linalg import LinearSolver
    from solver.transport import step

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dim", type=int, default=2, choices=(2, 3))
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--E", type=float, default=0.5)
    parser.add_argument("--steps", type=int, default=10)
    parser.add_argument("--conversions", type=int, default=5)
    arguments = parser.parse_args()
    grain_radius = 0.05 if arguments.dim == 2 else 0.15
    resolved = REGISTRY["li_air_discharge"].resolve({"dim": arguments.dim, "size": arguments.size, "E": arguments.E, "grain_radius": grain_radius})
    labels = electrode_image(arguments.dim, arguments.size, resolved["porosity"], resolved["grain_radius"], resolved["seed"])

    def build(flow_update: float) -> tuple[Discharge, float]:
        start = time.perf_counter()
        run = Discharge(labels, {**resolved, "flow_update": flow_update})
        run.rebuild()
        return run, time.perf_counter() - start

    run, full = build(1.0)
    dt, scheme = resolved["dt"], resolved["transport_scheme"]
    concentration = np.zeros(run.geometry.fluid.shape[0])  # on every particle
    concentration[run.geometry.fluid] = run.transport.steady()

    def one_step() -> None:
        fluid = run.geometry.fluid
        concentration[fluid], record = step(run.transport, concentration[fluid], dt, scheme)
        run.growth.deposit(run.geometry.points[fluid], record.consumed)
        run.growth.full()

    def convert(target: Discharge) -> float:
        """Turn one pore voxel next to the middle of the cathode to deposit and rebuild; the time."""
        pore = np.argwhere(target.growth.labels == 0)
        target.growth.labels[tuple(pore[len(pore) // 2])] = 2
        before = target.geometry.fluid
        start = time.perf_counter()
        target.rebuild()
        elapsed = time.perf_counter() - start
        changed.append(int((before != target.geometry.fluid).sum()))
        return elapsed

    matrix, vector = run.transport.matrix, np.ones(run.transport.n_fluid)
    spmv = median_time(lambda: matrix @ vector, 50, warmup=10)
    quiet = median_time(one_step, arguments.steps, warmup=1)
    changed: list[int] = []
    rebuilds, after = [], []
    for _ in range(arguments.conversions):
        rebuilds.append(convert(run))
        start = time.perf_counter()
        one_step()
        after.append(time.perf_counter() - start)
    rebuild = float(np.median(rebuilds))
    first_after = float(np.median(after))
    resolved_flow = None
    if arguments.E != 0.0:
        with_flow, _ = build(0.0)
        cold_steps = with_flow.flow_steps
        conversions = max(1, arguments.conversions // 2)
        resolved_flow = float(np.median([convert(with_flow) for _ in range(conversions)]))
        warm_steps = (with_flow.flow_steps - cold_steps) / conversions
    n = run.geometry.fluid.shape[0]
    share = 100 * float(np.median(changed)) / n
    print(f"li_air_discharge, {arguments.dim}D, {arguments.size}^{arguments.dim} voxels, {n} particles ({int(run.geometry.fluid.sum())} fluid), "
          f"E = {arguments.E}; one SpMV with the transport matrix {1e3 * spmv:.3f} ms")
    rows = [
        ("step without a change of kinds", quiet),
        (f"rebuild after one voxel ({share:.2f} % of the particles), flow kept", rebuild),
        ("first step after that rebuild", first_after),
    ]
    if resolved_flow is not None:
        rows.append(("the rebuild with the flow solved again", resolved_flow))
    rows.append(("full build (neighbours, weights, all models)", full))
    for label, seconds in rows:
        print(f"{label:<58}{seconds:9.4f} s {seconds / spmv:9.0f} SpMV")
    print(f"rebuild / full build = {rebuild / full:.3f}" + (f"; with the flow solved again {resolved_flow / full:.3f}" if resolved_flow is not None else ""))
    if resolved_flow is not None:
        print(f"steady Stokes steps: {cold_steps} from rest, {warm_steps:.0f} per re-solve from the last flow ({warm_steps / cold_steps:.2f})")
    step_matrix = (sp.diags(run.transport.volume / dt) - run.transport.matrix).tocsc()
    start = time.perf_counter()
    factor = spla.splu(step_matrix, permc_spec="COLAMD")
    factorise = time.perf_counter() - start
    rhs = np.random.default_rng(0).random(step_matrix.shape[0])
    lu_solve = median_time(lambda: factor.solve(rhs), 20, warmup=2)
    amg = LinearSolver("bicgstab", "ruge_stuben", rtol=run.transport.rtol, amg_options=HELMHOLTZ_AMG_OPTIONS)
    amg.set_matrix(step_matrix.tocsr())
    amg.solve(rhs)  # the hierarchy
    amg_solve = median_time(lambda: amg.solve(rhs), 5)
    fill = (factor.L.nnz + factor.U.nnz) / step_matrix.nnz
    print(f"step matrix: sparse LU fill {fill:.1f}x, factorisation {factorise / spmv:.0f} SpMV, solve {lu_solve / spmv:.1f} SpMV; "
          f"AMG-BiCGSTAB solve {amg_solve / spmv:.0f} SpMV")


if __name__ == "__main__":
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as every scene runs (ekflow.scenes.scene.run_scene)
        main()
