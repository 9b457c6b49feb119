# python scripts/envelope.py hydra.run.dir=DIR : the envelope evaluation (issue 11 item 4).
# Flights the estimators were never tuned on, defined here before the run: level flight across
# the speed range, the four manoeuvres of conf/case/, head-, tail- and crosswinds, a 1-cosine
# gust family. Both sensor variants of the evaluation, every estimator of the evaluation.
defaults:
  - evaluate              # vehicle, controller, sim, sensors, estimators and their configs
  - fit_check: default    # the bias alarm's thresholds (conf/fit_check/default.yaml)
  - _self_

variants:                 # realistic (primary) and noise-free, as in conf/evaluate.yaml
  - name: realistic       # paper noise, every estimator reads the measured state
    sensors: {}
    estimator_overrides:
      vt: {use_true_state: false}
      ekf: {initial_state: measurement}
  - name: noise_free
    sensors: {accel_sigma_mps2: 0.0, velocity_sigma_mps: 0.0, angle_sigma_rad: 0.0, rate_sigma_radps: 0.0, position_xy_sigma_m: 0.0, position_z_sigma_m: 0.0}
    estimator_overrides:
      ekf: {initial_state: measurement, wind_process_sigma: 8.56, state_process_sigma: [0.001, 0.001, 0.001, 1.0e-4, 1.0e-4, 1.0e-4, 0.0671, 0.0671, 0.0671, 0.01, 0.01, 0.01]}  # tuned without noise (docs/tuning.md, study ekf_noise_free)

level:                    # level flight north in the case-3 wind (mean (1, 1, -1) m/s, sigma 0.2, L 100 m)
  base: case3             # wind, window and altitude from conf/case/case3.yaml
  speeds_mps: [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]  # issue 11 (30: the manoeuvres' reference)
  duration_s: 40.0        # s; assumed (window 10 s to the end, as case 3)
  seed: 101               # first seed; flight i uses seed + i (none is a reported case's); assumed
manoeuvres:               # conf/case/NAME.yaml -> the level flight whose rmse it is held to (1.5x; issue 11), nearest to its mean planned speed; fixed before the run
  decel: 20.0             # 30 -> 15 m/s
  accel: 25.0             # 15 -> 40 m/s
  turn: 25.0              # 90 deg at 25 m/s
  climb: 30.0             # 3 m/s climb at 30 m/s
  climb_shear: 30.0       # the climb through a power-law shear
steady_winds:             # level 30 m/s north in a steady wind (NED, m/s) plus case-3 turbulence
  base: case3
  duration_s: 40.0        # s; assumed
  seed: 121               # first seed; assumed
  winds_mps:              # named by what a north-flying vehicle feels: headwind, tailwind, crosswind
    - [-2.5, 0.0, 0.0]
    - [-5.0, 0.0, 0.0]
    - [2.5, 0.0, 0.0]
    - [5.0, 0.0, 0.0]
    - [0.0, 2.5, 0.0]
    - [0.0, 5.0, 0.0]
gusts:                    # MIL-F-8785C 1-cosine gusts in calm air at 30 m/s
  speed_mps: 30.0
  altitude_m: 100.0
  duration_s: 20.0        # s; assumed (the longest gust, 120 m, lasts 4 s)
  t0_s: 5.0               # s, gust onset; assumed
  seed: 141               # first seed; assumed
  lengths_m: [10.0, 30.0, 60.0, 120.0]   # issue 11: lengths 10-120 m
  amplitudes_mps:         # issue 11: amplitudes up to 3 m/s
    vertical: [0.0, 0.0, -3.0]
    longitudinal: [3.0, 0.0, 0.0]
bars:                     # the goals of issue 11 (the paper's case-3 bars), fixed before the run
  level_mean_err_noise_free_mps: 0.02
  level_mean_err_mps: {vt: 0.04, ekf: 0.06, ekf_accel: 0.06, smoother: 0.04}
  manoeuvre_rmse_ratio: 1.5
  gust_estimators: [smoother, ekf_accel]  # issue 12: a 1-cosine gust over 30-120 m recovered within 10 % of its peak
  gust_min_length_m: 30.0
  gust_peak_tolerance: 0.1
fit_check_estimators: [smoother]  # the bias alarm on the default estimator: every flight here has the right model, so it must stay silent (issue 11.6)
n_jobs: 2                 # flights in parallel (joblib processes); 2 = this machine's cores
verbose: false

hydra:
  run:
    dir: runs/envelope/${now:%Y-%m-%d_%H-%M-%S}
