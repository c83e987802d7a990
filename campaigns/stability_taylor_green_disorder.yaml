# Stability from a disordered start: Taylor-Green at Re = 0.01 on a perturbed lattice (uniform
# noise of 0.3 dx per coordinate), nx = 20, h = 0.75 dx, dt = 10 and 100 times the explicit
# viscous limit 0.1 h^2 Re = 1.40625e-6, every scheme and both operator families.
name: stability_taylor_green_disorder
scene: taylor_green
parameters: {Re: 0.01, nx: 20, h_per_dx: 0.75, noise: 0.3, t_end: 2.8125e-3, frame: eulerian}
sweep:
  grid:                                  # 2 x 3 x 2 = 12 runs
    dt: [1.40625e-5, 1.40625e-4]
    scheme: [explicit, implicit1, implicit2]
    operators: [standard, corrected]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/stability/taylor_green_disorder
