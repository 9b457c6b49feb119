# @package _global_
# python scripts/tune.py -m +tuning=ekf_accel [variant=noise_free]: the free constants of the
# accelerometer-aided filter that its per-log likelihood tuning does not set (docs/tuning.md).
# The wind model's constants are chosen per log by the innovation likelihood (tune: true, no
# truth); what is left: the prior of the initial wind and whether the measured state's noise
# enters R.  The likelihood search's own settings (tuning.*) and linearisation_passes are
# numerics (measured converged), not tuned here.
defaults:
  - override /estimator: ekf_accel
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
    n_trials: 12          # assumed: a trial costs ~65 s of CPU (the likelihood search on 8 flights), the machine is shared
    n_jobs: 1             # trials in one process (the cached logs stay in memory)
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 13            # assumed
      n_startup_trials: 6   # random trials before TPE models the objective; assumed
    params:
      estimator.initial_wind_sigma_mps: tag(log, interval(0.3, 30.0))        # m/s, prior std of the initial wind
      estimator.initial_wind_rate_sigma_mps2: tag(log, interval(0.1, 10.0))  # m/s^2, prior std of its slope (integrated_random_walk)
      estimator.state_noise_in_R: choice(true, false)
