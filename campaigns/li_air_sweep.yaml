# Li-air cathode pore: how the surface potential zeta of the Li2O2 deposits, the applied field
# E and the deposit fraction change the flow through the pore. implicit1 (backward Euler), as
# the seed recommends for oscillation-free runs; gravity at its default 100/Re.
name: li_air_sweep
scene: li_air_pore
parameters: {nx: 32, scheme: implicit1, t_end: 0.5, Re: 0.02, kappa: 20, frame: eulerian}
sweep:
  grid:                                  # 4 x 3 x 3 = 36 runs
    zeta: [0, -1, -2, -4]
    E: [0, 0.2, 0.5]
    deposit_fraction: [0, 0.2, 0.4]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/li_air_sweep
