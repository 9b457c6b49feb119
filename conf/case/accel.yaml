# Manoeuvre (issue 11): acceleration 15 -> 40 m/s at 1.43 m/s^2 in the case-3 wind.
name: accel
description: "Acceleration 15 -> 40 m/s (5-22.5 s) in case-3 wind and turbulence"
duration_s: 40.0          # s; assumed (ramp plus at least 10 s of hold to score the tracking)
altitude_m: 100.0         # m, start altitude; as the paper's cases
seed: 12                  # wind/sensor seed; assumed (not case 3's 0: another turbulence realisation)
window_s: [10.0, null]    # s, metric window (null: to the end); assumed as case 3
wind:                     # case 3's wind and turbulence (paper Table 3 setting)
  mean_mps: [1.0, 1.0, -1.0]
  turbulence: {sigma_mps: [0.2, 0.2, 0.2], scale_m: [100.0, 100.0, 100.0]}
plan:                     # t_s [s], speed_mps [m/s ground speed], heading_deg [deg], climb_mps [m/s]; issue 11
  - {t_s: 0.0, speed_mps: 15.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 5.0, speed_mps: 15.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 22.5, speed_mps: 40.0, heading_deg: 0.0, climb_mps: 0.0}
