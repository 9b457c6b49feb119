# python scripts/evaluate.py hydra.run.dir=DIR  (what `make evaluate` runs)
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - estimator@vt: vt
  - estimator@ekf: ekf
  - estimator@ekf_accel: ekf_accel
  - estimator@smoother: smoother
  - paper: numbers
  - _self_

cases: [case1, case2, case3, case4, case5]
seed: null                # null: each case's own seed (conf/case/*.yaml); an int overrides all (Monte Carlo)
duration_s: null          # null: each case's duration; a number shortens every case (tests, quick looks)
checkpoints: null         # folder of exported networks; null = the shipped checkpoints/
coefficients: networks    # networks | analytic (ablation without surrogate error)
final_window_s: 5.0       # s, the last seconds of each flight whose mean error is reported as the final error (results.json final_mean_err_mps); assumed
ekf_turbulence_from_case: true  # paper: V of Eq. (33) = diag of the case's turbulence sigma^2
estimators: [vt, ekf, ekf_accel, smoother]  # run on every case (each needs its `estimator@NAME` default above)
paper_bar_of: {ekf_accel: ekf, smoother: vt}  # estimator -> whose paper bar it is held to (vt, ekf: their own); issue 12 holds the smoother to the VT's, the causal filter to the KF's
# Sensor variants, the first is primary (results.json "cases"). A variant sets the sensor noise
# of the flights and may override estimator keys; flights and estimates that two variants share
# are computed once. The paper's Table 2 sigma_y of 4.7e-5 m/s for the VT is far below what
# 0.05 m/s^2 accelerometer noise allows (see the Cramer-Rao bound in the report): its figures
# look noise-free, so the noise-free variant is run too.
variants:
  - name: realistic       # what a user gets: the paper's sensor sigmas as noise, every estimator reads the measured state and starts from its first measurement
    sensors: {}
    estimator_overrides:
      vt: {use_true_state: false}
      ekf: {initial_state: measurement}
  - name: paper           # the paper's setting: the same noisy flights, the VT reads the exact state ("all states available"), the EKF starts from the true x(0)
    sensors: {}
    estimators: [vt, ekf]
    estimator_overrides:
      vt: {use_true_state: true}
      ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0}  # from the true x(0) the tuning set prefers no start-up (J 0.4248 at 0, 0.4292 at 0.25 m/s; docs/tuning.md)
  - name: noise_free      # the same R in the estimators, no noise in the measurements
    sensors: {accel_sigma_mps2: 0.0, velocity_sigma_mps: 0.0, angle_sigma_rad: 0.0, rate_sigma_radps: 0.0, position_xy_sigma_m: 0.0, position_z_sigma_m: 0.0}
    estimator_overrides:
      ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0, wind_process_sigma: 8.56, state_process_sigma: [0.001, 0.001, 0.001, 1.0e-4, 1.0e-4, 1.0e-4, 0.0671, 0.0671, 0.0671, 0.01, 0.01, 0.01]}  # process noise tuned on the tuning set without noise (docs/tuning.md, study ekf_noise_free): the realistic setting is 3x worse there; no start-up from the true x(0), as the paper variant (without noise the tuning set is indifferent: J 0.0871 / 0.0872)
n_jobs: 2                 # cases in parallel (processes forked from the evaluation's, which start with its imports; joblib's where the platform cannot fork; a case's variants share its flights); 2 = this machine's cores; 1 = in this process
verbose: false

hydra:
  run:
    dir: runs/evaluate/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/evaluate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: seed=${seed}
