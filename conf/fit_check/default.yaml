# Bias alarm (issue 11 item 6; src/rotorwind/estimation/fit_check.py, docs/fit_check.md).
# Per window, each channel's mean residual r is compared with its standard error SE from the
# sensor sigmas, inflated by a model-error floor: z = r / sqrt(SE^2 + floor^2); the alarm
# fires when max |z| exceeds the Bonferroni bound of false_alarm over all windows x channels.
enabled: true
window_s: 10.0            # s, averaging window; assumed: long enough that 0.1 m/s velocity noise leaves SE = 0.014 m/s^2 on a velocity derivative, short enough for 2+ windows on a 30 s log
start_s: 5.0              # s, estimator transient skipped (the VT/EKF settle in < 2 s on the case-1 step, README); assumed
false_alarm: 1.0e-3       # -, false-alarm probability per log under the null (z variance <= 1); assumed
floor:                    # model-error floors: the misfit a correct model leaves
  accel_mps2: 0.05        # m/s^2, accelerometer residual; TBD
  velocity_mps2: 0.01     # m/s^2, velocity-derivative residual; TBD
  rate_radps2: 0.01       # rad/s^2, rate-derivative residual; TBD
