# Manoeuvre (issue 11): climb at 3 m/s (about 66 m) at 30 m/s, then level off, in the case-3 wind.
name: climb
description: "Climb at 3 m/s (10-30 s) at 30 m/s, level-off at 35 s, in case-3 wind and turbulence"
duration_s: 45.0          # s; assumed (ramp plus at least 10 s of hold to score the tracking)
altitude_m: 100.0         # m, start altitude; as the paper's cases
seed: 14                  # wind/sensor seed; assumed (not case 3's 0: another turbulence realisation)
window_s: [10.0, null]    # s, metric window (null: to the end); assumed as case 3
wind:                     # case 3's wind and turbulence (paper Table 3 setting)
  mean_mps: [1.0, 1.0, -1.0]
  turbulence: {sigma_mps: [0.2, 0.2, 0.2], scale_m: [100.0, 100.0, 100.0]}
plan:                     # t_s [s], speed_mps [m/s ground speed], heading_deg [deg], climb_mps [m/s]; issue 11
  - {t_s: 0.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 5.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 10.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 3.0}
  - {t_s: 30.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 3.0}
  - {t_s: 35.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
