# Stability, Taylor-Green at Re = 0.01 (one of stability_<scene>.yaml; `ekflow report` takes
# their output folders together). nx = 20, h = 0.75 dx: the explicit viscous limit is
# 0.1 h^2 Re = 1.40625e-6. Swept: dt = 1, 10 and 100 times that limit, every scheme, both
# operator families, and two run lengths: 20 and 200 times the largest step (2 000 and
# 20 000 steps at the limit; the vortex itself decays as e^{-7896 t}).
name: stability_taylor_green
scene: taylor_green
parameters: {Re: 0.01, nx: 20, h_per_dx: 0.75, frame: eulerian}
sweep:
  grid:                                  # 3 x 3 x 2 x 2 = 36 runs
    dt: [1.40625e-6, 1.40625e-5, 1.40625e-4]
    scheme: [explicit, implicit1, implicit2]
    operators: [standard, corrected]
    t_end: [2.8125e-3, 2.8125e-2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 900
output: results/stability/taylor_green
