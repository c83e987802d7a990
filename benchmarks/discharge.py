"""Cost of a li_air_discharge step, with and without a change of kinds.

    python benchmarks/discharge.py                 # 2D generated cathode, 128 voxels a side (16 k particles)
    python benchmarks/discharge.py --size 64 --E 0  # smaller, no electro-osmotic flow

Prints, in units of one SpMV with the O₂ transport matrix (timed in the same process):

- a step without a change of kinds: the transport step, the deposition and the check for
  full voxels (median over steps);
- the rebuild after one voxel turns to deposit (under 1 % of the particles change): new
  phases, distances and mirrors, the boundary assembly, the matrices and hierarchies of PB,
  the flow (steady Stokes under the field) and the transport, on the stencil and pair weights
  kept from the start;
- a full build of the same: the neighbour search and the pair weights too;

and the rebuild over the full build.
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
    from solver.transport import step

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=128)
    parser.add_argument("--E", type=float, default=0.5)
    parser.add_argument("--steps", type=int, default=10)
    arguments = parser.parse_args()
    parameters = REGISTRY["li_air_discharge"].resolve({"size": arguments.size, "E": arguments.E, "grain_radius": 0.05})
    labels = electrode_image(2, arguments.size, parameters["porosity"], parameters["grain_radius"], parameters["seed"])

    start = time.perf_counter()
    run = Discharge(labels, parameters)
    run.rebuild()
    full = time.perf_counter() - start
    fluid = run.geometry.fluid
    c = run.transport.steady()
    matrix, vector = run.transport.matrix, np.ones(run.transport.n_fluid)
    spmv = median_time(lambda: matrix @ vector, 20, warmup=10)
    step_times = []
    for _ in range(arguments.steps):
        t0 = time.perf_counter()
        c, record = step(run.transport, c, parameters["dt"], parameters["transport_scheme"])
        run.growth.deposit(run.geometry.points[fluid], record.consumed)
        run.growth.full()
        step_times.append(time.perf_counter() - t0)
    quiet = float(np.median(step_times))
    # one pore voxel next to carbon turns to deposit
    pore = np.argwhere(run.growth.labels == 0)
    run.growth.labels[tuple(pore[len(pore) // 2])] = 2
    t0 = time.perf_counter()
    run.rebuild()
    rebuild = time.perf_counter() - t0
    changed = int((fluid != run.geometry.fluid).sum())
    n = fluid.shape[0]
    print(f"li_air_discharge, 2D, {arguments.size}^2 voxels, {n} particles ({int(fluid.sum())} fluid), E = {arguments.E}; "
          f"one SpMV with the transport matrix {1e3 * spmv:.3f} ms")
    print(f"{'step without a change of kinds':<44}{quiet:9.4f} s {quiet / spmv:9.0f} SpMV")
    print(f"{'rebuild after one voxel (' + str(changed) + ' particles, ' + f'{100 * changed / n:.2f} %)':<44}{rebuild:9.4f} s {rebuild / spmv:9.0f} SpMV")
    print(f"{'full build (neighbours, weights, all models)':<44}{full:9.4f} s {full / spmv:9.0f} SpMV")
    print(f"rebuild / full build = {rebuild / full:.2f}")


if __name__ == "__main__":
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as every scene runs (ekflow.scenes.scene.run_scene)
        main()
