# @package _global_
# Monte Carlo over seeds: python scripts/evaluate.py -m +experiment=monte_carlo
# (= python scripts/evaluate.py -m seed='range(0,20)' 'cases=[case2,case3,case5]' +experiment=monte_carlo)
# writes <sweep dir>/summary/aggregate.{json,md,png} at the end (scripts/aggregate.py does the same for any sweep dir)
defaults:
  - override /hydra/launcher: local_joblib

cases: [case2, case3, case5]
n_jobs: 1                 # the launcher runs the seeds in parallel already
variants:                 # what a user gets: paper noise, every estimator on the measured state
  - name: realistic
    sensors: {}
    estimator_overrides: {vt: {use_true_state: false}, ekf: {initial_state: measurement}}

hydra:
  callbacks:
    sweep_summary:          # when the last job ends: figure + JSON + markdown table into <sweep dir>/summary
      _target_: rotorwind.evaluation.sweep_summary.SweepSummary
      kind: monte_carlo
      confidence: 0.95      # two-sided interval of the mean over seeds; assumed
  sweeper:
    params:
      seed: range(0,20)
