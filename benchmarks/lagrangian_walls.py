"""Validation of the Lagrangian frame next to solids: the lid-driven cavity and the cylinder lattice.

    python benchmarks/lagrangian_walls.py                    # cavity Re 100 nx 64; cylinders c 0.1, 0.2, 0.3 at nx 64 to t 20
    python benchmarks/lagrangian_walls.py --skip-cylinders   # the cavity only
    python benchmarks/lagrangian_walls.py --re1000           # also the cavity at Re 1000, nx 128 (hours on 2 cores)
    python benchmarks/lagrangian_walls.py --images           # a charged 3D image: the shift's anti-pairing term and the divergence clean-up, each on and off (5 min)
    python benchmarks/lagrangian_walls.py --images --targets 0.05 0.1 0.15   # the same image with both on, at each clean-up target

Each case is the scene run as ``ekflow scene NAME --set frame=lagrangian ...`` runs it (every
other parameter at its default), and the line printed is the run dataset's diagnostics:

- cavity: the largest centreline deviation from Ghia et al. (1982) (u along x = 0.5, v along
  y = 0.5, interpolated from the particles), the time the centreline check stopped the run,
  the run's wall time;
- cylinders: K = F/(μU) against Sangani & Acrivos (1982), at t_end and the largest error over
  the checks once per viscous time, for 20 viscous times;
- both: the smallest distance of a fluid particle to a surface at the end (in spacings), how
  often the wall layer moved a particle and its longest move, and the nearest-neighbour
  separations of the fluid particles within 1.5 spacings of a surface against those further
  away (smallest and 5th percentile: how even the first layers are kept).

``--images``: ``random_electrode`` in 3D (8³ voxels, grain_radius 0.2, refine 2, κ 20 so that
κ dx = 1.25, ζ -2, E 0.1, no body force: electro-osmosis alone) in the Lagrangian frame, with
the shift's anti-pairing term (``ekflow.scenes.porous_media.IMAGE_PAIRING``) and the divergence
clean-up (``IMAGE_CLEANUP_ITERATIONS``) each on and off, against fixed
particles at the same h 1.6 dx marched the same 200 steps. Each line: status, electro-osmotic
flow rate, the largest defect a projection left and the clean-up's work, and the fluid's
nearest-neighbour separations at the end (smallest, 1st percentile, how many below 0.3 dx).
With ``--targets``, the run with both on once for each clean-up target
(``solver.flow.cleanup.CLEANUP_TARGET``) instead.
"""

from __future__ import annotations

import argparse
import math

import numpy as np
from scipy.spatial import cKDTree

from ekflow.scenes import run_scene
from ekflow.scenes import porous_media
from solver.flow import cleanup

#: The charged 3D image of ``--images``: κ dx = 1.25, electro-osmosis alone.
IMAGE = {"dim": 3, "size": 8, "grain_radius": 0.2, "body_force": 0.0}


def separations(dataset, distance, dx: float, periodic: bool) -> tuple[float, float, float, float]:
    """Nearest-neighbour separations of the fluid particles, in spacings: (smallest, 5th percentile) within 1.5 dx of a surface, then further away."""
    fluid = dataset["kind"].values == 0
    points = np.stack([dataset["x"].values[fluid], dataset["y"].values[fluid]], axis=1)
    tree = cKDTree(np.mod(points, 1.0), boxsize=1.0) if periodic else cKDTree(points)
    gap, _ = tree.query(np.mod(points, 1.0) if periodic else points, k=2)
    gap = gap[:, 1] / dx
    near = distance(points) < 1.5 * dx
    return float(gap[near].min()), float(np.percentile(gap[near], 5)), float(gap[~near].min()), float(np.percentile(gap[~near], 5))


def layer_text(separation: tuple[float, float, float, float]) -> str:
    return (f"nearest-neighbour separation within 1.5 dx of a surface: smallest {separation[0]:.2f} dx, 5th percentile "
            f"{separation[1]:.2f} dx; further away {separation[2]:.2f} dx, {separation[3]:.2f} dx")


def cavity(nx: int, reynolds: float) -> None:
    dataset, result = run_scene("lid_driven_cavity", {"nx": nx, "Re": reynolds, "frame": "lagrangian"})
    dx = 1.0 / nx
    line = f"lid_driven_cavity Re {reynolds:g} nx {nx}: {result.status}"
    if result.status != "ok":
        print(f"{line} ({result.reason}) at t {float(dataset['t_final']):.3g}, {float(dataset['wall_time']):.0f} s")
        return
    separation = separations(dataset, lambda p: np.minimum(np.minimum(p[:, 0], 1 - p[:, 0]), np.minimum(p[:, 1], 1 - p[:, 1])), dx, False)
    print(f"{line}; Ghia deviation u {float(dataset['ghia_max_error_u']):.4f}, v {float(dataset['ghia_max_error_v']):.4f}; "
          f"stopped at t {float(dataset['t_final']):.3g} (steady {int(dataset['reached_steady'])}, "
          f"centreline change {float(dataset['centreline_change']):.1e} per unit time) in {float(dataset['wall_time']):.0f} s, "
          f"{int(dataset['n_steps'])} steps")
    print(f"  min wall distance {float(dataset['min_wall_distance']) / dx:.3f} dx; wall layer moves {int(dataset['wall_layer_moves'])}, "
          f"longest {float(dataset['largest_wall_layer_move']):.3f} dx")
    print(f"  {layer_text(separation)}")


def cylinders(nx: int, fractions: list[float], t_end: float) -> None:
    for fraction in fractions:
        dataset, result = run_scene("cylinder_lattice", {"nx": nx, "solid_fraction": fraction, "frame": "lagrangian", "t_end": t_end})
        dx = 1.0 / nx
        line = f"cylinder_lattice c {fraction:g} nx {nx} t {t_end:g}: {result.status}"
        if result.status != "ok":
            print(f"{line} ({result.reason}) at t {float(dataset['t_final']):.3g}, {float(dataset['wall_time']):.0f} s")
            continue
        radius = math.sqrt(fraction / math.pi)

        def surface(points):
            offset = points - 0.5
            offset -= np.round(offset)
            return np.sqrt((offset**2).sum(axis=1)) - radius

        separation = separations(dataset, surface, dx, True)
        signed = float(dataset["drag_K"]) / float(dataset["drag_K_reference"]) - 1.0
        print(f"{line}; K {float(dataset['drag_K']):.2f} against {float(dataset['drag_K_reference']):.2f} ({signed:+.2%}), "
              f"largest error over the viscous times {float(dataset['drag_K_error_max']):.2%}; {float(dataset['wall_time']):.0f} s")
        print(f"  min surface distance {float(dataset['min_wall_distance']) / dx:.3f} dx; wall layer moves {int(dataset['wall_layer_moves'])}, "
              f"longest {float(dataset['largest_wall_layer_move']):.3f} dx")
        print(f"  {layer_text(separation)}")


def images(targets: list[float] | None = None) -> None:
    reference, _ = run_scene("random_electrode", {**IMAGE, "h_per_dx": 1.6, "method": "march", "dt": 0.01, "t_end": 2.0})
    fixed = float(reference["flow_rate_electroosmotic"])
    print(f"random_electrode 3D 8^3, grain_radius 0.2, kappa 20, E 0.1, body force 0; fixed particles, h 1.6 dx, 200 steps: "
          f"electro-osmotic flow rate {fixed:.5f}")
    defaults = porous_media.IMAGE_PAIRING, porous_media.IMAGE_CLEANUP_ITERATIONS
    target = cleanup.CLEANUP_TARGET
    variants = [("plain shift, no clean-up", 0.0, 0, target), ("anti-pairing, no clean-up", defaults[0], 0, target),
                ("plain shift, clean-up", 0.0, defaults[1], target), ("anti-pairing and clean-up (defaults)", *defaults, target)]
    if targets:
        variants = [(f"anti-pairing and clean-up to {value:g}", *defaults, value) for value in targets]
    try:
        for label, pairing, iterations, cleanup.CLEANUP_TARGET in variants:
            # both are read when a frame is made, the target at every step
            porous_media.IMAGE_PAIRING, porous_media.IMAGE_CLEANUP_ITERATIONS = pairing, iterations
            dataset, result = run_scene("random_electrode", {**IMAGE, "frame": "lagrangian"})
            line = f"  lagrangian, {label}: {result.status}"
            if result.status != "ok":
                print(f"{line} ({result.reason}) at t {float(dataset['t_final']):.3g}, {float(dataset['wall_time']):.0f} s")
                continue
            flow = float(dataset["flow_rate_electroosmotic"])
            fluid = dataset["kind"].values == 0
            points = np.stack([dataset[axis].values[fluid] for axis in ("x", "y", "z")], axis=1)
            dx = 1.0 / (IMAGE["size"] * 2)
            gap, _ = cKDTree(np.mod(points, 1.0), boxsize=1.0).query(np.mod(points, 1.0), k=2)
            gap = gap[:, 1] / dx
            print(f"{line}; flow rate {flow:.5f} ({flow / fixed - 1:+.1%}); largest projection defect "
                  f"{float(dataset['largest_projection_defect']):.2f}, clean-up on {int(dataset['cleanup_steps'])} steps "
                  f"({int(dataset['cleanup_iterations'])} CG iterations); separation smallest {gap.min():.3f} dx, 1st percentile "
                  f"{np.percentile(gap, 1):.2f} dx, {int((gap < 0.3).sum())} of {gap.size} below 0.3 dx; {float(dataset['wall_time']):.0f} s")
    finally:
        porous_media.IMAGE_PAIRING, porous_media.IMAGE_CLEANUP_ITERATIONS = defaults
        cleanup.CLEANUP_TARGET = target


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--nx", type=int, default=64)
    parser.add_argument("--fractions", type=float, nargs="+", default=[0.1, 0.2, 0.3])
    parser.add_argument("--t-end", type=float, default=20.0, help="cylinders: viscous times (Re 1)")
    parser.add_argument("--skip-cavity", action="store_true")
    parser.add_argument("--skip-cylinders", action="store_true")
    parser.add_argument("--re1000", action="store_true", help="also the cavity at Re 1000, nx 128")
    parser.add_argument("--images", action="store_true", help="the charged 3D image alone (anti-pairing and clean-up on and off)")
    parser.add_argument("--targets", type=float, nargs="+", help="with --images: the clean-up targets to run instead")
    arguments = parser.parse_args()
    if arguments.images:
        images(arguments.targets)
        return
    if not arguments.skip_cavity:
        cavity(arguments.nx, 100.0)
    if not arguments.skip_cylinders:
        cylinders(arguments.nx, arguments.fractions, arguments.t_end)
    if arguments.re1000:
        cavity(128, 1000.0)


if __name__ == "__main__":
    main()
