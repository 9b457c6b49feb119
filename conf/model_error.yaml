# python scripts/model_error.py hydra.run.dir=DIR   (docs/model_error.md)
# Model-error budget (issue 12 item 6): the truth flown with one vehicle parameter off by
# +/- step_pct, the estimators built with the nominal vehicle, noise-free sensors.
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper          # the estimators' R (the flights themselves are noise-free)
  - case: case3             # the case-3 wind (mean (1, 1, -1) m/s, Dryden sigma 0.2 m/s)
  - estimator@estimator_configs.vt: vt
  - estimator@estimator_configs.ekf: ekf
  - estimator@estimator_configs.smoother: smoother
  - _self_

case:
  seed: 101               # -, turbulence seed; not the reported case 3's (seed 0): a sensitivity, not a tuned constant
  duration_s: 30.0        # s; assumed, shorter than case 3's 50 s (the window mean converges in ~10 s)
estimators: [vt, smoother, ekf]  # entries of estimator_configs to run
estimator_configs:
  ekf:
    initial_state: truth  # paper: x_e(0) = x(0), as the evaluation sets it
    initial_wind_sigma_mps: 0.0  # no start-up from the true x(0), as the evaluation's paper variant (docs/tuning.md)
parameters: [mass, inertia, rotor_radius, lift_slope, drag_fx, drag_fz]  # rotorwind.experiments.model_error.PARAMETERS
step_pct: 5.0             # %, relative error of each parameter; issue 12 (mass 5 % high measured)
linearity: true           # also fly -step_pct: central slope and a linearity figure
accel_bias_mps2: 0.01     # m/s^2, accelerometer bias added per body axis; issue 12
accel_axes: [x, y, z]
window_s: [10.0, null]    # s, window of the mean bias (null: to the end); as case 3 (after the 10 s transient)
target_bias_mps: 0.05     # m/s, wind bias the tolerance column is computed for; issue 12
coefficients: networks    # networks | analytic
checkpoints: null         # folder of exported networks; null = the shipped ones
progress: true            # tqdm bar over the runs
verbose: false

hydra:
  run:
    dir: runs/model_error/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/model_error/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
