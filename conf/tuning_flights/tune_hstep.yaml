# Tuning flight: horizontal step (head- and cross-wind), no vertical wind.
name: tune_hstep
description: "Horizontal step (ug, vg) = (0.8, -0.6) m/s at t = 4 s, 30 m/s"
duration_s: 20.0          # s; assumed
speed_mps: 30.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 102                 # assumed
window_s: [0.0, null]     # s; assumed
step_time_s: 4.0          # s
wind:
  step: {t0_s: 4.0, delta_mps: [0.8, -0.6, 0.0]}
