# python scripts/estimate.py log=PATH estimator=vt|ekf hydra.run.dir=DIR
defaults:
  - vehicle: shrouded_fan
  - sensors: paper
  - estimator: vt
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
