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
    n_trials: 14          # assumed: what the shared machine allowed (a trial: ~10 s of CPU, 1-3 min on the loaded machine)
    n_jobs: 1             # trials in one process (the cached logs stay in memory)
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 13            # assumed
      n_startup_trials: 6   # random trials before TPE models the objective; assumed
    params:
      estimator.costate: choice(leaky, algebraic)  # literal left out: an undamped co-state, objective 1.05 m/s (shipped 0.21) and 9 min in the first attempt's trial 1 (docs/tuning.md)
      estimator.leak_time_s: tag(log, interval(0.02, 5.0))        # s, read by the leaky form
      estimator.algebraic_gain: tag(log, interval(1.0e-4, 1.0))   # -, read by the algebraic form
      estimator.metric: choice(gradient, gauss_newton)
      estimator.gauss_newton_gain: tag(log, interval(0.5, 500.0)) # 1/(m s), read by gauss_newton
