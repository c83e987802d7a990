"""Benchmarks of the electrode scenes: sphere-array drag against Zick & Homsy, and 3D image runs.

    python benchmarks/electrode.py spheres            # sc 0.064, 0.125, 0.216 and bcc 0.064, 0.125; nx 16..48
    python benchmarks/electrode.py spheres --nx 16 24 # coarser, faster
    python benchmarks/electrode.py spheres --method march   # time-marched (t_end 3, steady_tol 1e-4)
    python benchmarks/electrode.py image --size 32    # 3D random electrode: particles, bytes per particle, step cost

``spheres`` prints K, its error against the shipped reference (Zick & Homsy 1982 for sc; the
Sangani & Acrivos 1982 series for bcc) for each lattice, and the observed order: the slope of
log |error| against log nx over the lattices given.

``image`` builds the flow model of a 3D ``random_electrode`` image (overlapping spheres,
refine 2, h = dx) and prints the particles, the build time, the peak resident memory of this
process over the particles (``ru_maxrss``: the whole process, Python and compiled code
included) and the cost of one implicit1 step in SpMV (the median step time over the median
time of one product with its pressure Laplacian, measured in the same process).
"""

from __future__ import annotations

import argparse
import math
import resource
import time

import numpy as np
from _timing import median_time

from ekflow.scenes import run_scene

SPHERE_CASES = (("sc", 0.064), ("sc", 0.125), ("sc", 0.216), ("bcc", 0.064), ("bcc", 0.125))


def spheres(nx_values: list[int], method: str) -> None:
    print(f"{'case':<12}" + "".join(f"{'nx ' + str(n):>18}" for n in nx_values) + f"{'order':>8}")
    for arrangement, fraction in SPHERE_CASES:
        cells, errors = [], []
        for nx in nx_values:
            start = time.perf_counter()
            _, result = run_scene("sphere_lattice", {"arrangement": arrangement, "solid_fraction": fraction, "nx": nx, "method": method})
            elapsed = time.perf_counter() - start
            if result.status != "ok":
                cells.append(f"{result.status:>18}")
                errors.append(math.nan)
                continue
            d = result.diagnostics
            signed = d["drag_coefficient"] / d["drag_coefficient_reference"] - 1.0
            errors.append(abs(signed))
            cells.append(f"{d['drag_coefficient']:7.3f} {100 * signed:+5.2f}% {elapsed:3.0f}s")
        good = [(n, e) for n, e in zip(nx_values, errors) if np.isfinite(e) and e > 0]
        order = -np.polyfit(np.log([n for n, _ in good]), np.log([e for _, e in good]), 1)[0] if len(good) > 1 else math.nan
        print(f"{arrangement + ' ' + str(fraction):<12}" + "".join(cells) + f"{order:8.2f}")


def image(size: int, porosity: float, grain_radius: float, refine: int, steps: int) -> None:
    from ekflow.scenes.random_electrode import electrode_image
    from ekflow.scenes.voxels import voxel_geometry
    from solver.flow import DivergedError, FlowModel, FlowState, Walls
    from solver.flow.schemes import TIME_SCHEMES
    from solver.kernels import KERNELS
    from solver.operators import Stencil

    labels = electrode_image(3, size, porosity, grain_radius, 0)
    kernel = KERNELS["wendland_c2"]
    spacing = 1.0 / size / refine
    imported = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    start = time.perf_counter()
    geometry = voxel_geometry(labels, refine, 1.0 / size, (False,) * 3, kernel.support * spacing + 1e-12)
    walls = Walls(geometry.fluid, geometry.surface_distance, np.zeros_like(geometry.points), geometry.mirror, beta_max=3.0)
    n_fluid = int(geometry.fluid.sum())
    force = np.zeros((n_fluid, 3))
    force[:, 0] = 1.0
    # as the scenes build it: the stencil does not outlive the model's assembly
    model = FlowModel(Stencil.build(geometry.points, geometry.volume, geometry.box, spacing, kernel), 1.0, "corrected", lambda t: force, walls)
    build = time.perf_counter() - start
    n = geometry.points.shape[0]
    built_peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"3D random electrode {size}^3 voxels, refine {refine}, porosity {porosity}: {n} particles ({n_fluid} fluid), "
          f"{model.mean_neighbours:.1f} neighbours, {model.n_regions} pressure regions; built in {build:.1f} s")
    print(f"  peak RSS after the build {built_peak / 2**20:.0f} MiB = {built_peak / n:.0f} bytes per particle "
          f"({(built_peak - imported) / n:.0f} above the {imported / 2**20:.0f} MiB of the interpreter, libraries and image)", flush=True)
    state = FlowState(np.zeros_like(force), np.zeros(n_fluid))
    scheme = TIME_SCHEMES["implicit1"]
    times = []
    for _ in range(steps):
        t0 = time.perf_counter()
        try:
            state, _ = scheme.step(model, state, 0.05)
        except DivergedError as error:
            print(f"  step {len(times) + 1}: {error.reason}")
            return
        times.append(time.perf_counter() - t0)
    laplacian, vector = model.pressure_laplacian, np.ones(n_fluid)
    spmv = median_time(lambda: laplacian @ vector, 10, warmup=10)
    step = float(np.median(times[steps // 2:]))
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(f"  peak RSS {peak / 2**20:.0f} MiB = {peak / n:.0f} bytes per particle ({(peak - imported) / n:.0f} above the start)")
    print(f"  implicit1 step (median of the last {steps - steps // 2} of {steps}) {step:.3f} s = {step / spmv:.0f} SpMV "
          f"(one SpMV with the pressure Laplacian: {1e3 * spmv:.2f} ms)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    s = sub.add_parser("spheres")
    s.add_argument("--nx", type=int, nargs="+", default=[16, 24, 32, 48])
    s.add_argument("--method", choices=["steady", "march"], default="steady")
    i = sub.add_parser("image")
    i.add_argument("--size", type=int, default=32)
    i.add_argument("--porosity", type=float, default=0.6)
    i.add_argument("--grain-radius", type=float, default=0.12)
    i.add_argument("--refine", type=int, default=2)
    i.add_argument("--steps", type=int, default=10)
    arguments = parser.parse_args()
    if arguments.what == "spheres":
        spheres(arguments.nx, arguments.method)
    else:
        image(arguments.size, arguments.porosity, arguments.grain_radius, arguments.refine, arguments.steps)


if __name__ == "__main__":
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):  # as every scene runs (ekflow.scenes.scene.run_scene)
        main()
