# @package _global_
# python scripts/tune.py -m +tuning=vt_refine: second VT study, the leaky form only (the first
# study's best five trials were all leaky, its algebraic trials 0.32-1.36 m/s), leak time and
# gain over narrower ranges, both metrics (the first study sampled gauss_newton with the leaky
# form only once).  docs/tuning.md.
defaults:
  - override /estimator: vt
  - override /hydra/sweeper: optuna
  - _self_

study: vt_refine_${variant}
record: docs/tuning/${study}.json
estimator:
  costate: leaky

hydra:
  callbacks:
    study_record: {_target_: rotorwind.tuning.record.StudyRecord}
  sweeper:
    direction: minimize
    study_name: ${study}
    storage: null
    n_trials: 8           # assumed: what the shared machine allowed
    n_jobs: 1
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 14            # assumed (another seed than the first study)
      n_startup_trials: 3 # assumed
    params:
      estimator.metric: choice(gradient, gauss_newton)
      estimator.leak_time_s: tag(log, interval(0.05, 1.0))        # s
      estimator.gauss_newton_gain: tag(log, interval(2.0, 200.0)) # 1/(m s), read by gauss_newton
