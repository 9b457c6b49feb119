# @package _global_
# python scripts/tune.py -m +tuning=vt [variant=noise_free]: the VT's free constants (docs/tuning.md)
defaults:
  - override /estimator: vt
  - override /hydra/sweeper: optuna
  - _self_

record: docs/tuning/${study}.json

hydra:
  callbacks:
    study_record: {_target_: rotorwind.tuning.record.StudyRecord}
  sweeper:
    direction: minimize
    study_name: ${study}
    storage: null
    n_trials: 40          # assumed: ~7 per free constant, the machine is shared
    n_jobs: 1             # trials in one process (the cached logs stay in memory)
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 13            # assumed
      n_startup_trials: 10  # random trials before TPE models the objective; assumed
    params:
      estimator.costate: choice(leaky, literal, algebraic)
      estimator.leak_time_s: tag(log, interval(0.02, 5.0))        # s, read by the leaky form
      estimator.algebraic_gain: tag(log, interval(1.0e-4, 1.0))   # -, read by the algebraic form
      estimator.metric: choice(gradient, gauss_newton)
      estimator.gauss_newton_gain: tag(log, interval(0.5, 500.0)) # 1/(m s), read by gauss_newton
