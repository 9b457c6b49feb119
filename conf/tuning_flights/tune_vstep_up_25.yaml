# Tuning flight: larger updraft step, later, at 25 m/s.
name: tune_vstep_up_25
description: "Vertical step wg = -1.3 m/s (updraft) at t = 6 s, 25 m/s"
duration_s: 25.0          # s; assumed
speed_mps: 25.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 105                 # assumed
window_s: [0.0, null]     # s; assumed
step_time_s: 6.0          # s
wind:
  step: {t0_s: 6.0, delta_mps: [0.0, 0.0, -1.3]}
