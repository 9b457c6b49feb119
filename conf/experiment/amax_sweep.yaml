# @package _global_
# Paper claim: a_MAX trades turbulence reproduction against the speed of the mean estimate.
# python scripts/evaluate.py -m +experiment=amax_sweep ; python scripts/claims.py claim=amax sweep_dir=...
defaults:
  - override /hydra/launcher: local_joblib

cases: [case1, case3]
estimators: [vt, ekf]
variants:                 # the paper's setting (a claim about the paper's estimators)
  - name: paper
    sensors: {}
    estimator_overrides: {vt: {use_true_state: true}, ekf: {initial_state: truth, initial_wind_sigma_mps: 0.0}}  # as the evaluation's paper variant (no start-up from the true x(0): docs/tuning.md)

hydra:
  callbacks:
    sweep_summary:          # when the last job ends: figure + JSON + markdown table into <sweep dir>/summary
      _target_: rotorwind.evaluation.sweep_summary.SweepSummary
      kind: amax
  sweep:
    dir: multirun/amax/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.override_dirname}
  sweeper:
    params:
      vt.a_max_mps2: 0.1,0.3,1.0,3.0,10.0
