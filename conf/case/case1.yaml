# Case 1 (paper Fig. 4): vertical step gust, updraft of 1 m/s after 5 s.
name: case1
description: "Vertical step gust wg = -1 m/s at t = 5 s (paper Fig. 4)"
duration_s: 20.0          # s; paper
speed_mps: 30.0           # m/s, initial level flight north; paper
altitude_m: 100.0         # m; paper
seed: 0                   # sensor-noise seed; assumed
window_s: [0.0, null]    # s, window of the max-error metrics (null: to the end); paper quotes max errors over the flight
step_time_s: 5.0          # s, time of the step for overshoot/settling metrics
wind:
  step: {t0_s: 5.0, delta_mps: [0.0, 0.0, -1.0]}   # paper: ascending gust of 1 m/s after 5 s
