# Tuning flight: vertical step of another sign, size and time than case 1 (a downdraft).
name: tune_vstep_down
description: "Vertical step wg = +0.6 m/s (downdraft) at t = 3 s, 30 m/s"
duration_s: 20.0          # s; assumed (short: tuning)
speed_mps: 30.0           # m/s; assumed
altitude_m: 100.0         # m; assumed
seed: 101                 # sensor-noise seed; assumed (disjoint from the cases' 0..19)
window_s: [0.0, null]     # s, scored over the whole flight (null: to the end); assumed, as case 1
step_time_s: 3.0          # s, time of the step
wind:
  step: {t0_s: 3.0, delta_mps: [0.0, 0.0, 0.6]}
