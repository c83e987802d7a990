# Stability, Gouy-Chapman: the nonlinear Poisson-Boltzmann Newton solve at the hard end of its
# range, zeta up to 40 (sinh 40 = 1e17) and kappa up to 100 (Debye length 0.01 L, 1 to 4
# particle spacings at nx = 100 and 400).
name: stability_gouy_chapman
scene: gouy_chapman
sweep:
  grid:                                  # 4 x 3 x 2 x 2 = 48 runs
    zeta: [1, 10, 20, 40]
    kappa: [10, 50, 100]
    nx: [100, 400]
    operators: [standard, corrected]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/stability/gouy_chapman
