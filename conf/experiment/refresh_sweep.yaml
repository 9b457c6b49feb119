# @package _global_
# Paper claim: an EKF refresh threshold above 5 % "does not always permit the convergence".
# python scripts/evaluate.py -m +experiment=refresh_sweep ; python scripts/claims.py claim=refresh sweep_dir=...
defaults:
  - override /hydra/launcher: local_joblib

cases: [case3, case4]
estimators: [vt, ekf]
variants:                 # the paper's setting (a claim about the paper's estimators): the paper's EKF, steady gain from t = 0 (no start-up, whose own tolerances follow the refresh threshold)
  - name: paper
    sensors: {}
    estimator_overrides: {vt: {use_true_state: true}, ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0}}

hydra:
  callbacks:
    sweep_summary:          # when the last job ends: figure + JSON + markdown table into <sweep dir>/summary
      _target_: rotorwind.evaluation.sweep_summary.SweepSummary
      kind: refresh
  sweep:
    dir: multirun/refresh/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  sweeper:
    params:
      ekf.refresh_threshold: 0.01,0.02,0.05,0.1,0.2,0.5
