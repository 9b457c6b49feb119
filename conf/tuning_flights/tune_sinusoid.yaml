# Tuning flight: the Eq. (36) gust shape with another period (20 s, cases 4/5: 50 s) and amplitudes.
name: tune_sinusoid
description: "ug = -1.2 sin^2(2 pi t/20), vg = 0.8, wg = 0.7 sin(2 pi t/20) m/s, 30 m/s"
duration_s: 30.0          # s; assumed
speed_mps: 30.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 104                 # assumed
window_s: [3.0, null]     # s, after the vg step at t = 0+; assumed
wind:
  sinusoid: {period_s: 20.0, amplitude_mps: [-1.2, 0.8, 0.7]}
