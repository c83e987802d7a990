# Stability, electro-osmotic slit flow: zeta up to 40 and kappa up to 100 at nx = 40, every time
# scheme at the scene's default step dt = 2 Re (for `explicit` that is 32 000 times its viscous
# limit 0.1 h^2 Re, h = 1/40), long enough to reach steady state (at most 100 steps).
name: stability_eof_channel
scene: eof_channel
parameters: {nx: 40, E: 1, frame: eulerian}
sweep:
  grid:                                  # 3 x 3 x 3 = 27 runs
    zeta: [1, 10, 40]
    kappa: [2, 20, 100]
    scheme: [explicit, implicit1, implicit2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/stability/eof_channel
