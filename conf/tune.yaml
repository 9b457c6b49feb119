# python scripts/tune.py -m +tuning=vt|ekf [variant=noise_free]   (docs/tuning.md)
# One trial = the estimator with the sampler's constants on every flight of the tuning set
# (conf/tuning_flights/, disjoint from the reported cases); the study = Hydra's Optuna sweeper
# over the estimator's config group, its search space in conf/tuning/<estimator>.yaml.
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - estimator: vt
  - _self_

study: ${estimator.name}_${variant}
flights: [tune_vstep_down, tune_hstep, tune_dryden, tune_sinusoid, tune_vstep_up_25, tune_sin_turb_25, tune_dryden_35, tune_step3d_35]  # the tuning set: every flight of conf/tuning_flights/
duration_s: null          # null: each flight's duration; a number shortens every flight (tests, quick looks)
variant: realistic        # the sensor variant tuned for (below): realistic (the evaluation's primary) | noise_free
# As conf/evaluate.yaml: a variant sets the flights' sensor noise and the estimator keys it
# overrides; the estimators' R stays the paper's (sensors: paper).
variants:
  realistic:              # the paper's sensor sigmas as noise; every estimator reads the measured state and starts from its first measurement
    sensors: {}
    estimator_overrides:
      vt: {use_true_state: false}
      ekf: {initial_state: measurement}
  noise_free:             # the same R in the estimators, no noise in the measurements
    sensors: {accel_sigma_mps2: 0.0, velocity_sigma_mps: 0.0, angle_sigma_rad: 0.0, rate_sigma_radps: 0.0, position_xy_sigma_m: 0.0, position_z_sigma_m: 0.0}
    estimator_overrides:
      ekf: {initial_state: truth}
# The objective, fixed before any run (rotorwind/tuning/objective.py says why):
# J = mean over flights of [ rms_t |e| + max_weight * max_{t,k} |e_k| ] over each flight's window.
objective:
  max_weight: 0.25        # -, weight of the max-error term; assumed: the two terms of one size for white noise
  step_allowance_s: 2.0   # s, after a step the stepped component's first 2 s are left out of the max term; assumed (a 1.3 m/s step at a_MAX = 1 m/s^2 takes 1.3 s)
velocity_process_sigma: null  # m/s^2/sqrt(s): when set, the u v w entries of estimator.state_process_sigma (EKF studies)
rate_process_sigma: null      # rad/s^2/sqrt(s): when set, the p q r entries of estimator.state_process_sigma (EKF studies)
ekf_turbulence_from_case: true  # paper: V of Eq. (33) = diag of the flight's turbulence sigma^2 (as the evaluation)
cache_dir: runs/tuning/cache  # simulated tuning flights, keyed by a digest of their configs and the simulator's source; null: simulate every trial
record: null              # JSON file the study record is copied to when the sweep ends (the studies: docs/tuning/<study>.json)
checkpoints: null         # folder of exported networks; null = the shipped ones
coefficients: networks    # networks | analytic
verbose: false

hydra:
  run:
    dir: runs/tune/${study}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/tune/${study}/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job_logging:
    root: {level: WARNING}  # one line per trial from the sweeper, not the job's own logs
  hydra_logging:
    loggers: {alembic: {level: WARNING}}  # optuna's storage plugins, silent
