# Speed against error, electro-osmotic slit flow (steady state, zeta = 1, kappa = 2, E = 1).
# Swept: resolution x smoothing length x operator family x implicit scheme. Not swept:
# `explicit` (the scene's default step, 2 Re, is 900 to 128 000 times the explicit viscous
# limit at these nx and h, and reaching steady state at that limit takes 2e4-1e6 steps: the
# stability campaign runs it instead) and frame (eulerian only).
name: speed_vs_error_eof_channel
scene: eof_channel
parameters: {zeta: 1, kappa: 2, E: 1, frame: eulerian}
sweep:
  grid:                                  # 4 x 2 x 2 x 2 = 32 runs
    nx: [10, 20, 40, 80]
    h_per_dx: [1.0, 1.5]
    operators: [standard, corrected]
    scheme: [implicit1, implicit2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/speed_vs_error/eof_channel
