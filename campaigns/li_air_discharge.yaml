# Li-air cathode discharge until the pores clog: how the reaction rate Da, the surface
# potential zeta of the carbon, the applied field E and the porosity set the capacity and the
# clogging time. 2D generated electrodes of 24 x 24 voxels (about 640 particles a run); Da, dt
# and output_every are zipped so that every Da clogs in some 20-40 steps with about ten outputs.
# 153-174 s on 2 workers of a 2-core machine. The two runs at Da 0.1, E 0.5, porosity 0.6 end
# failed: the electro-osmotic steady solve runs out of its 2000 steps at t = 35.
name: li_air_discharge
scene: li_air_discharge
parameters: {dim: 2, size: 24, grain_radius: 0.1, seed: 0, t_end: 400}
sweep:
  grid:                                  # 2 x 2 x 2 grid x 4 zipped rows = 32 runs
    zeta: [-2, -4]
    E: [0, 0.5]
    porosity: [0.6, 0.7]
  zip:
    Da: [0.1, 1, 10, 100]
    dt: [5, 1, 0.2, 0.05]
    output_every: [15, 4, 1, 0.2]
cluster: {workers: 2, threads_per_worker: 1}
retries: 0
run_timeout: 600
output: results/li_air_discharge
