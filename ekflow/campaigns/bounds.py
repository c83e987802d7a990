"""A campaign's largest run against the memory of one worker, before anything is launched.

(And ``threads_per_worker`` against this machine's cores, for a local cluster; the number of
local workers is capped by :func:`ekflow.campaigns.schema.default_workers`.)

A run's memory is estimated from its particle count (the scene's
:meth:`~ekflow.scenes.scene.Scene.estimated_particles`) and the bytes one particle takes,
measured on ``taylor_green`` (peak resident memory of ``run_scene``, less the 0.3 GB that a
process holds before its first particle, nx = 50 to 400):

================  ==========  ===========
frame             2D          3D
================  ==========  ===========
eulerian          1.6 KB      3.4 KB
lagrangian        9 KB        40 KB
================  ==========  ===========

(the Lagrangian frame rebuilds neighbour lists and operators as the particles move, with a
larger smoothing length); the 3D image scenes hold more (4.8 KB per particle at 1.15e6
particles of ``random_electrode``, ``docs/performance.md``). The estimate rounds these up
(:data:`BYTES_PER_PARTICLE`), taking the dimension from the scene
(:meth:`~ekflow.scenes.scene.Scene.estimated_dimension`: ``dim``, an image's axes, 3 for
``sphere_lattice``) and the frame from ``frame`` (without one the particles are fixed: eulerian).
Every registered scene estimates its particles from its parameters (and an image's header; an upper bound:
``tests/ekflow/test_scene_estimates.py``); a run of a scene that gives ``None`` is not checked. A run
whose estimate exceeds what one worker may use is refused with the estimate: the machine's
memory divided among the local workers, or a SLURM job's memory among its worker processes. A
remote scheduler's workers are not known here, so nothing is checked for ``cluster.address``.
"""

from __future__ import annotations

import os
from typing import Any, Sequence

from ekflow.campaigns.errors import CampaignError
from ekflow.campaigns.expand import Run
from ekflow.campaigns.schema import Campaign, default_workers

BASE_BYTES = 400e6
BYTES_PER_PARTICLE = {("eulerian", 2): 2e3, ("eulerian", 3): 5e3, ("lagrangian", 2): 10e3, ("lagrangian", 3): 45e3}
GIB = float(1 << 30)


def estimated_memory(scene: Any, parameters: dict[str, Any]) -> tuple[int, float] | None:
    """``(particles, bytes)`` a run of ``scene`` with resolved ``parameters`` needs, or ``None``."""
    particles = scene.estimated_particles(parameters)
    if particles is None:
        return None
    dim = 3 if scene.estimated_dimension(parameters) == 3 else 2
    # a scene without a frame parameter keeps its particles fixed
    frame = "lagrangian" if parameters.get("frame") == "lagrangian" else "eulerian"
    return particles, BASE_BYTES + particles * BYTES_PER_PARTICLE[(frame, dim)]


def machine_memory() -> float:
    """This machine's physical memory in bytes."""
    return float(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))


def worker_memory(campaign: Campaign, runs: int) -> tuple[float, str] | None:
    """Bytes one worker may use, and how that was worked out; ``None`` for a remote scheduler."""
    spec = campaign.cluster
    if spec.kind == "address":
        return None
    if spec.kind == "slurm":
        from dask.utils import parse_bytes

        processes = spec.slurm["cores"] // spec.threads_per_worker
        job = float(parse_bytes(spec.slurm["memory"]))
        return job / processes, f"cluster.slurm.memory {spec.slurm['memory']} / {processes} workers per job"
    workers = default_workers(spec, runs)
    total = machine_memory()
    return total / workers, f"this machine's {total / GIB:.1f} GiB / {workers} workers"


def check_resources(campaign: Campaign, runs: Sequence[Run]) -> None:
    """Refuse the campaign when a local worker would have more threads than the machine has
    cores, or when its largest run cannot fit in one worker's memory.

    Raises
    ------
    CampaignError
        One line naming the field, or the run with its particles and memory and the memory
        it would have.
    """
    from ekflow.scenes import SCENES

    cores = os.cpu_count() or 1
    threads = campaign.cluster.threads_per_worker
    if campaign.cluster.kind == "local" and threads > cores:
        # checked here, not in the schema: a campaign folder from a bigger machine is still
        # read (status, collect) on a smaller one; only running it here is refused
        raise CampaignError(
            f"{campaign.source}: cluster.threads_per_worker: {threads} threads on a machine of {cores} cores; "
            f"allowed: 1 to {cores}"
        )
    available = worker_memory(campaign, len(runs))
    if available is None or not runs:
        return
    scene = SCENES[campaign.scene]
    largest: tuple[float, int, Run] | None = None
    for run in runs:
        estimate = estimated_memory(scene, run.parameters)
        if estimate is not None and (largest is None or estimate[1] > largest[0]):
            largest = (estimate[1], estimate[0], run)
    if largest is None or largest[0] <= available[0]:
        return
    needed, particles, run = largest
    raise CampaignError(
        f"{campaign.source}: sweep: run {run.index} ({run.label()}) needs about {particles:.3g} particles and "
        f"{needed / GIB:.1f} GiB of memory, more than a worker has ({available[0] / GIB:.1f} GiB: {available[1]}); "
        "allowed: runs that fit (a smaller nx, fewer workers, or a cluster with more memory)"
    )
