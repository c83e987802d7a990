"""Imported last by the forkserver local workers are forked from: the solver's cached kernels, loaded once.

Loading a kernel from numba's cache takes its time in every new process (about 0.5 s for the
solver's module-level kernels here); loaded in the forkserver
(:data:`ekflow.campaigns.forkserver.WORKER_PRELOAD`), it is done once, while the campaign
process imports and validates, and every worker forked afterwards has the machine code
already. Importing this module does that loading (a forkserver runs nothing but imports).
"""

from ekflow.campaigns.warmup import load_cached_kernels

#: Kernel versions this process loaded when it imported this module.
LOADED = load_cached_kernels()
