# @package _global_
# Paper claim: "the number of neurons for each hidden layer which satisfy [max error < 1 % of the
# maximum value] is greater than 18".  Sweeps the width of both hidden layers, all twelve
# coefficients, the same data and the same training budget for every width (docs/width_sweep.md).
#   python scripts/train.py -m +experiment=width_sweep                 # reduced budget, 7 widths
#   python scripts/train.py -m +experiment=width_sweep width_budget=full 'model.hidden=[8,8],[12,12]'
#   (writes <sweep dir>/summary/width_sweep.* at the end; python scripts/width_sweep.py sweep_dir=...
#   re-summarises a sweep, also beside others: compare_dirs=[...])
defaults:
  - /width_budget: reduced          # reduced | full (conf/width_budget/; full = the shipped training); assumed
  - override /hydra/launcher: local_joblib   # joblib, 2 jobs at a time (one per core); assumed

threads: 1                # -, torch threads per job: 2 joblib jobs share the 2 cores; assumed
export_dir: ${hydra:runtime.output_dir}/export  # path; each job's own directory, never the shipped checkpoints/ (also without -m); assumed
figure_every_n_epochs: 0  # epochs; TensorBoard figures at the end of each job only; assumed

hydra:
  callbacks:
    sweep_summary:          # when the last job ends: width_sweep.{md,json,png} into <sweep dir>/summary
      _target_: rotorwind.evaluation.sweep_summary.SweepSummary
      kind: width
      target_pct: 1.0       # %, max error target of every network; paper
      claim_min_width: 18   # tanh units; paper: the widths meeting the target are "greater than 18"
  sweep:
    dir: multirun/width_sweep/${now:%Y-%m-%d_%H-%M-%S}  # path of the sweep (the summary's sweep_dir); assumed
    subdir: ${hydra.job.num}        # job number; the width is read from <job>/.hydra/config.yaml
  sweeper:
    params:
      # tanh units in each of the two hidden layers; paper's network: 20; the other widths assumed
      model.hidden: "[8,8],[12,12],[16,16],[18,18],[20,20],[24,24],[32,32]"
