# Stability from a heavily disordered start on moving particles: Taylor-Green at Re = 100 on a
# lattice perturbed by uniform noise of 0.3 dx per coordinate, nx = 32, the Lagrangian frame
# with and without particle shifting, both implicit schemes and both operator families.
name: stability_taylor_green_shifting
scene: taylor_green
parameters: {Re: 100, nx: 32, noise: 0.3, t_end: 0.5, frame: lagrangian}
sweep:
  grid:                                  # 2 x 2 x 2 = 8 runs
    shifting: [true, false]
    scheme: [implicit1, implicit2]
    operators: [standard, corrected]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/stability/taylor_green_shifting
