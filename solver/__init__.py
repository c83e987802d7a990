"""ekflow's numerics: SPH kernels, neighbour search, particle distributions and operators.

Depends on numpy, scipy, numba and pyamg only; never imports :mod:`ekflow`.
"""

# Part of every campaign run's key: bump it whenever the numerics change, so that a campaign
# rerun recomputes instead of reusing results of other code.
__version__ = "0.12.0"
