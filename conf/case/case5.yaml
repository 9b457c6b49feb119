# Case 5 (paper Fig. 8): case 4 plus Dryden turbulence.
name: case5
description: "Case 4 gust plus Dryden turbulence sigma = (0.2, 0.05, 0.1) m/s, L = 100 m (paper Fig. 8)"
duration_s: 50.0          # s; assumed equal to case 4
speed_mps: 30.0
altitude_m: 100.0
seed: 0
window_s: [5.0, null]     # s (null: to the end); assumed as case 4
wind:
  sinusoid: {period_s: 50.0, amplitude_mps: [2.0, 0.5, -1.0]}
  turbulence: {sigma_mps: [0.2, 0.05, 0.1], scale_m: [100.0, 100.0, 100.0]}
