# python scripts/estimate.py log=PATH estimator=smoother|ekf_accel|vt|ekf hydra.run.dir=DIR
defaults:
  - vehicle: shrouded_fan
  - sensors: paper
  - estimator: smoother  # offline logs: the fixed-interval smoother (issue 12; 12-seed case-3 rmse 0.57/0.60/0.43 x the VT's on the measured state)
  - fit_check: default   # bias alarm thresholds (conf/fit_check/default.yaml)
  - _self_

log: ???                  # path of a flight log (.npz, .csv, .parquet)
checkpoints: null         # folder of exported networks; null = the shipped checkpoints/
coefficients: networks    # networks | analytic (ablation: the analytic models, no surrogate error)
verbose: false

hydra:
  run:
    dir: runs/estimate/${estimator.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/estimate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
score_from_s: 10.0        # s, start of the window of rmse/mean in estimate.json (issue 4: "after 10 s"); assumed
