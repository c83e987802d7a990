# The demo campaign: `ekflow run campaigns/quickstart.yaml` (about 13 s on 2 cores, 45 s on a fresh install).
# The seed's benchmark, ek_corners: gravity-driven flow down a channel cell past four charged
# corner blocks, with an applied field along the channel. Swept: the blocks' potential, the
# Reynolds number and the time scheme, each at two resolutions (the time step follows the
# spacing). Results: results/quickstart/campaign.nc (ekflow.open_campaign("results/quickstart")).
name: quickstart
scene: ek_corners
parameters: {method: march, t_end: 0.5, E: 0.1, kappa: 10}   # fixed for every run; march: time-marched, so the schemes differ
sweep:
  grid:                                  # Cartesian product: 3 x 2 x 2
    zeta: [0, -1, -4]
    Re: [0.02, 1.0]
    scheme: [implicit1, implicit2]
  zip:                                   # varied together: 2 rows
    nx: [32, 64]
    dt: [0.004, 0.002]
cluster: {workers: 2, threads_per_worker: 1}
retries: 1
run_timeout: 600
output: results/quickstart
