# Bias alarm (issue 11 item 6; src/rotorwind/estimation/fit_check.py, docs/model_error.md).
# Per window, each channel's mean residual r is compared with its standard error SE from the
# sensor sigmas, inflated by a model-error floor: z = r / sqrt(SE^2 + floor^2); the alarm
# fires when max |z| exceeds the Bonferroni bound of false_alarm over all windows x channels.
enabled: true
window_s: 10.0            # s, averaging window; assumed: long enough that 0.1 m/s velocity noise leaves SE = 0.014 m/s^2 on a velocity derivative, short enough for 2+ windows on a 30 s log
start_s: 5.0              # s, estimator transient skipped (the VT/EKF settle in < 2 s on the case-1 step, README); assumed
false_alarm: 1.0e-3       # -, false-alarm probability per log under the null (z variance <= 1); assumed
floor:                    # model-error floors, tuned on flights none of the five reported cases (docs/model_error.md): case-3 wind seeds 11, 12 (30 s), level 20 m/s seed 5, each correct and 10 % heavy, noise-free and paper noise, VT and EKF
  accel_mps2: 0.05        # m/s^2, accelerometer residual (the estimate's misfit); tuned: 1.4x the largest on correct logs (0.036, EKF with paper noise: its own wind noise)
  velocity_mps2: 0.01     # m/s^2, velocity-derivative residual (kinematics vs accelerometer); tuned: 3x the largest noise-free-state one on correct logs (0.0034, VT); an accelerometer bias above ~0.04 m/s^2 fires
  rate_radps2: 0.01       # rad/s^2, rate-derivative residual (moment equations); tuned: 2.5x the largest on correct logs (0.0039); 10 % mass gives 0.31-0.45; 0.005 fired on a turn (seed 13) with a 0.022 roll residual and no wind bias
max_sideslip_deg: 30.0    # deg, mean |sideslip| beyond which estimate.json (model_fit.sideslip) and one warning say the operating-point schedule is unverified: its sideslip treatment (the rotor's cyclic and rate terms turned into the wind frame, exact by axisymmetry) is tested against direct sideslip trims up to 30 deg (tests/test_schedule_sideslip.py); was 3 deg while the schedule had no sideslip (0.007 m/s of v_g bias per degree)
