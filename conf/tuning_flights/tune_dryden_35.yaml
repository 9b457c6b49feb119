# Tuning flight: another mean wind (an updraft with a crosswind) and turbulence, at 35 m/s.
name: tune_dryden_35
description: "<ug, vg, wg> = (0.8, -1.2, -0.4) m/s, sigma = (0.15, 0.25, 0.25) m/s, L = 100 m, 35 m/s"
duration_s: 30.0          # s; assumed
speed_mps: 35.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 107                 # assumed
window_s: [5.0, null]     # s; assumed
wind:
  mean_mps: [0.8, -1.2, -0.4]
  turbulence: {sigma_mps: [0.15, 0.25, 0.25], scale_m: [100.0, 100.0, 100.0]}
