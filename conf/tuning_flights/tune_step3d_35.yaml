# Tuning flight: a 3-D step (all components at once), at 35 m/s.
name: tune_step3d_35
description: "Step (ug, vg, wg) = (-0.5, 0.4, 0.8) m/s at t = 5 s, 35 m/s"
duration_s: 20.0          # s; assumed
speed_mps: 35.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 108                 # assumed
window_s: [0.0, null]     # s; assumed
step_time_s: 5.0          # s
wind:
  step: {t0_s: 5.0, delta_mps: [-0.5, 0.4, 0.8]}
