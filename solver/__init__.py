"""ekflow's numerics: SPH kernels, neighbour search, particle distributions and operators.

Depends on numpy, scipy, numba and pyamg only; never imports :mod:`ekflow`.
"""

# Part of every campaign run's key: bump it whenever the numerics change, so that a campaign
# rerun recomputes instead of reusing results of other code. 0.2.0: incremental implicit1,
# Poisson-Boltzmann, the Lagrangian frame, the cheaper pressure solves. 0.3.0: Poisson guesses
# from earlier solutions, Helmholtz tolerance 1e-11, aggregation AMG for five-point stencils.
# 0.4.0: 3D solids and voxel images, one pressure constant per fluid region, the steady solve.
__version__ = "0.6.0"
