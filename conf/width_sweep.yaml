# Summary of a hidden-width sweep (issue 7; src/rotorwind/experiments/width_sweep.py):
#   python scripts/width_sweep.py sweep_dir=multirun/width_sweep/<time> [compare_dirs=[DIR2]]
sweep_dir: ???            # multirun directory of `train.py -m +experiment=width_sweep`
compare_dirs: []          # other sweeps (e.g. another training budget): tabulated beside it, drawn dashed
out_dir: null             # where width_sweep.{json,md,png} go; null: sweep_dir
target_pct: 1.0           # %, max |NN - analytic| < target_pct of max |analytic| over the box; paper
claim_min_width: 18       # tanh units per hidden layer; paper: the widths meeting the target are "greater than 18"
verbose: false            # true: full traceback on an error
hydra:
  run:
    # Hydra's own log and .hydra/ of the summary step (not inside sweep_dir: a mistyped
    # sweep_dir is reported as missing, not created)
    dir: runs/width_sweep/${now:%Y-%m-%d_%H-%M-%S}
