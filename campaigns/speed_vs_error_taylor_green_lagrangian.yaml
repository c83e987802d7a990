# Speed against error, Taylor-Green vortex on moving particles (the Lagrangian frame, with
# particle shifting), the same case as speed_vs_error_taylor_green.yaml: Re = 100, t_end = 0.5.
# The smoothing length and step are the frame's defaults, 1.5 dx and 0.15 h (a lattice start
# strained by the vortex needs a support of 3 dx); the explicit scheme is left out (its viscous step limit makes
# every step rebuild the operators for a tiny advance).
name: speed_vs_error_taylor_green_lagrangian
scene: taylor_green
parameters: {Re: 100, t_end: 0.5, frame: lagrangian}
sweep:
  grid:                                  # 3 x 2 x 2 = 12 runs
    nx: [16, 32, 48]
    operators: [standard, corrected]
    scheme: [implicit1, implicit2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/speed_vs_error/taylor_green_lagrangian
