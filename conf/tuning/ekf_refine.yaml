# @package _global_
# python scripts/tune.py -m +tuning=ekf_refine: second EKF study below the first's ranges (its
# best two trials, 0.53 m/s, sat at the lower ends: wind 0.054-0.055 m/s/sqrt(s), rate 0.001).
# docs/tuning.md.
defaults:
  - override /estimator: ekf
  - override /hydra/sweeper: optuna
  - _self_

study: ekf_refine_${variant}
record: docs/tuning/${study}.json

hydra:
  callbacks:
    study_record: {_target_: rotorwind.tuning.record.StudyRecord}
  sweeper:
    direction: minimize
    study_name: ${study}
    storage: null
    n_trials: 7           # assumed: what the shared machine allowed
    n_jobs: 1
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 14            # assumed (another seed than the first study)
      n_startup_trials: 3 # assumed
    params:
      estimator.wind_process_sigma: tag(log, interval(0.003, 0.3))  # m/s/sqrt(s)
      rate_process_sigma: tag(log, interval(1.0e-5, 0.01))           # rad/s^2/sqrt(s)
