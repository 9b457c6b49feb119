# Tuning flight: 3-D mean wind (a downdraft) with Dryden turbulence of other sigma and scale than cases 2, 3.
name: tune_dryden
description: "<ug, vg, wg> = (-1.0, 0.5, 0.6) m/s, sigma = (0.3, 0.3, 0.15) m/s, L = 200 m, 30 m/s"
duration_s: 30.0          # s; assumed
speed_mps: 30.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 103                 # turbulence and sensor-noise seed; assumed
window_s: [5.0, null]     # s, after the start-up transient from the zero initial estimate; assumed
wind:
  mean_mps: [-1.0, 0.5, 0.6]
  turbulence: {sigma_mps: [0.3, 0.3, 0.15], scale_m: [200.0, 200.0, 200.0]}
