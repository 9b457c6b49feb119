# python scripts/scheduled_ekf.py hydra.run.dir=DIR : refreshed vs scheduled EKF on the five cases
# (paper, after Fig. 8: the scheduled filter "calculates velocities that do not always tend to the real value").
defaults:
  - evaluate                                # the evaluation's cases, sensor variants, vehicle, controller, sim and refreshed EKF (estimator@ekf, conf/estimator/ekf.yaml)
  - estimator@scheduled: ekf_scheduled      # the scheduled filter: conf/estimator/ekf_scheduled.yaml (composes ekf.yaml)
  - _self_

estimators: [ekf]
variants:                   # the paper's setting (a claim about the paper's filters): x_e(0) = x(0), the steady gain from t = 0 (no start-up: initial_wind_sigma_mps 0, as the scheduled filter)
  - name: paper
    sensors: {}
    estimator_overrides: {ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0}, scheduled: {initial_state: truth}}  # paper: x_e(0) = x(0), steady gain from t = 0
  - name: noise_free
    sensors: {accel_sigma_mps2: 0.0, velocity_sigma_mps: 0.0, angle_sigma_rad: 0.0, rate_sigma_radps: 0.0, position_xy_sigma_m: 0.0, position_z_sigma_m: 0.0}
    estimator_overrides: {ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0}, scheduled: {initial_state: truth}}  # paper: x_e(0) = x(0), steady gain from t = 0
final_window_s: 5.0         # s, the last seconds of each flight whose mean error decides "tends to the true wind"; assumed
converged_tol_mps: 0.05     # m/s, every component of that mean error within this: "tends"; assumed (the paper's KF accuracy, ~5 % of the 1 m/s winds of cases 3-4)
figure_variant: noise_free  # sensor variant drawn in scheduled_ekf.png (the others get scheduled_ekf_<variant>.png); assumed: without noise the differences show

hydra:
  run:
    dir: runs/scheduled_ekf/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/scheduled_ekf/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
