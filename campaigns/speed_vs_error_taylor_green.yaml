# Speed against error, Taylor-Green vortex (one of three files: speed_vs_error_<scene>.yaml;
# `ekflow report` takes the three output folders together).
# Swept: resolution x smoothing length (neighbour count) x operator family x time scheme.
# The Lagrangian frame is in speed_vs_error_taylor_green_lagrangian.yaml (its own smoothing length).
# t_end = 0.5 (the vortex decays to e^{-0.4}); the explicit step is its own stability limit.
name: speed_vs_error_taylor_green
scene: taylor_green
parameters: {Re: 100, t_end: 0.5, frame: eulerian}
sweep:
  grid:                                  # 4 x 4 x 2 x 3 = 96 runs
    nx: [16, 32, 64, 96]
    h_per_dx: [0.75, 1.0, 1.5, 2.0]
    operators: [standard, corrected]
    scheme: [explicit, implicit1, implicit2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/speed_vs_error/taylor_green
