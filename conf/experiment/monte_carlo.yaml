# @package _global_
# Monte Carlo over seeds: python scripts/evaluate.py -m +experiment=monte_carlo
# (= python scripts/evaluate.py -m seed='range(0,20)' 'cases=[case2,case3,case5]' +experiment=monte_carlo)
# then: python scripts/aggregate.py sweep_dir=multirun/evaluate/<time>
defaults:
  - override /hydra/launcher: local_joblib

cases: [case2, case3, case5]
variants:
  - name: paper
    sensors: {}

hydra:
  sweeper:
    params:
      seed: range(0,20)
