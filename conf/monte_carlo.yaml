# python scripts/monte_carlo.py hydra.run.dir=DIR: the Monte Carlo of conf/experiment/monte_carlo.yaml
# (same cases, variant and summary), each case's seeds flown in one batch by the batched simulator
# (evaluation/monte_carlo.py), then evaluated seed by seed into DIR/seed=K/ and summarised into DIR/summary
defaults:
  - evaluate
  - _self_

cases: [case2, case3, case5]
variants:                 # as conf/experiment/monte_carlo.yaml
  - name: realistic
    sensors: {}
    estimator_overrides: {vt: {use_true_state: false}, ekf: {initial_state: measurement}}
n_seeds: 20               # seeds first_seed .. first_seed + n_seeds - 1 (the multirun's range(0,20))
first_seed: 0
confidence: 0.95          # two-sided interval of the mean over seeds; assumed (as the multirun's summary)
sim_batch_chunk: 4096     # flights per chunk of the batched simulator (flight/batch_simulate.py CHUNK); assumed
n_jobs: 1                 # the evaluation in this process: the batch's flights are handed over in memory

hydra:
  run:
    dir: multirun/monte_carlo/${now:%Y-%m-%d_%H-%M-%S}
