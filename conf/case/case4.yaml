# Case 4 (paper Fig. 7): 3-D variable gust of Eq. (36).
name: case4
description: "ug = 2 sin^2(2 pi t/Tm), vg = 0.5, wg = -sin(2 pi t/Tm), Tm = 50 s (paper Eq. 36, Fig. 7)"
duration_s: 50.0          # s; paper
speed_mps: 30.0
altitude_m: 100.0
seed: 0
window_s: [5.0, null]     # s, max-error window (null: to the end): after the first 5 s (issue definition)
wind:
  sinusoid: {period_s: 50.0, amplitude_mps: [2.0, 0.5, -1.0]}
