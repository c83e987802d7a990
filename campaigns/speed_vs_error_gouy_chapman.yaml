# Speed against error, Gouy-Chapman double layer (Poisson-Boltzmann only: no time scheme, no
# frame). Swept: resolution x smoothing length x operator family, at zeta = 4, kappa = 10.
name: speed_vs_error_gouy_chapman
scene: gouy_chapman
parameters: {zeta: 4, kappa: 10}
sweep:
  grid:                                  # 5 x 3 x 2 = 30 runs
    nx: [25, 50, 100, 200, 400]
    h_per_dx: [1.0, 1.5, 2.0]
    operators: [standard, corrected]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/speed_vs_error/gouy_chapman
