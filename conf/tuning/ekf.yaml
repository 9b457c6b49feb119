# @package _global_
# python scripts/tune.py -m +tuning=ekf [variant=noise_free]: the EKF's free constants (docs/tuning.md)
# The angle and position entries of state_process_sigma are not tuned: their kinematics are
# exact, the entries only keep the Riccati problem stabilisable.
defaults:
  - override /estimator: ekf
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
    n_trials: 10          # assumed: what the shared machine allowed (a trial: ~20 s of CPU, 3-8 min on the loaded machine)
    n_jobs: 1             # trials in one process (the cached logs stay in memory)
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 13            # assumed
      n_startup_trials: 4   # random trials before TPE models the objective; assumed
    # The two constants the filter's error depends on most (docs/tuning.md); with more time add
    #   estimator.wind_model: choice(random_walk, gauss_markov)
    #   estimator.gauss_markov_time_s: tag(log, interval(1.0, 100.0))  # s
    #   velocity_process_sigma: tag(log, interval(1.0e-4, 1.0))        # m/s^2/sqrt(s)
    params:
      estimator.wind_process_sigma: tag(log, interval(0.05, 10.0))  # m/s/sqrt(s)
      rate_process_sigma: tag(log, interval(1.0e-3, 3.0))            # rad/s^2/sqrt(s)
