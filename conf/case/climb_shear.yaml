# A climb through a wind shear (issue 11 item 3): power-law headwind growing with altitude.
name: climb_shear
description: "Climb at 3 m/s (10-30 s) at 30 m/s through a 1/7 power-law shear, 3 m/s from the north at 100 m"
duration_s: 45.0          # s; assumed
altitude_m: 100.0         # m, start altitude; as the paper's cases
seed: 15                  # assumed
window_s: [10.0, null]    # s; assumed as case 3
wind:
  shear:                  # ug(h) = -3 (h / 100 m)^(1/7): a headwind of 3.0 m/s at 100 m, 3.3 m/s at 166 m
    ref_altitude_m: 100.0 # m; assumed
    ref_mps: [-3.0, 0.0, 0.0]  # m/s NED at the reference altitude; assumed
    exponent: 0.143       # 1/7, the neutral-atmosphere power law (textbook value); assumed
  turbulence: {sigma_mps: [0.2, 0.2, 0.2], scale_m: [100.0, 100.0, 100.0]}  # case 3's
plan:
  - {t_s: 0.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 5.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
  - {t_s: 10.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 3.0}
  - {t_s: 30.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 3.0}
  - {t_s: 35.0, speed_mps: 30.0, heading_deg: 0.0, climb_mps: 0.0}
