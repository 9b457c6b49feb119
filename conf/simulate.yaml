# python scripts/simulate.py case=case3 hydra.run.dir=DIR
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - case: case3
  - _self_

log_format: npz          # npz | csv | parquet: format of DIR/flight.*
progress: true           # tqdm progress bar
verbose: false           # full tracebacks on errors

hydra:
  run:
    dir: runs/simulate/${case.name}/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/simulate/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
