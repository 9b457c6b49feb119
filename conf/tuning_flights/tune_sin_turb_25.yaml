# Tuning flight: Eq. (36) shape, 30 s period, with weak Dryden turbulence, at 25 m/s.
name: tune_sin_turb_25
description: "ug = 1.5 sin^2(2 pi t/30), vg = -0.4, wg = -0.8 sin(2 pi t/30) m/s + sigma 0.1 m/s, L = 100 m, 25 m/s"
duration_s: 30.0          # s; assumed
speed_mps: 25.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 106                 # assumed
window_s: [3.0, null]     # s; assumed
wind:
  sinusoid: {period_s: 30.0, amplitude_mps: [1.5, -0.4, -0.8]}
  turbulence: {sigma_mps: [0.1, 0.1, 0.1], scale_m: [100.0, 100.0, 100.0]}
