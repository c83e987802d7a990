"""Imported last by the forkserver local workers are forked from: numba started once for all of them.

The first kernel a process loads from numba's cache, or compiles, first pays numba's own
start-up: its typing and lowering registries. Done in the forkserver
(:data:`ekflow.campaigns.forkserver.WORKER_PRELOAD`), every worker forked afterwards has it
done. The kernels themselves are each worker's to load, in its warm-up, and only those its
runs call (:mod:`ekflow.campaigns.warmup`): a run calls a few of the versions numba's cache
holds for the solver, and loading all of them here would hold every worker back
(docs/performance.md, "Start-up"). Importing this module does the start-up (a forkserver
runs nothing but imports); it loads no kernel and starts no thread pool, after which a
process could not fork.
"""

from ekflow.campaigns.warmup import start_numba

start_numba()
