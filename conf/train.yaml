# Surrogate training (issue #3): python scripts/train.py [overrides]; -m for a sweep.
defaults:
  - vehicle: shrouded_fan
  - data: paper
  - model: mlp_2x20
  - optimizer: adam_lbfgs_lm
  - trainer: cpu
  - logger: tensorboard
  - _self_

seed: 0                   # -, weight-initialisation and minibatch-order seed; assumed
threads: 2                # -, torch intra-op threads (the reference machine has 2 cores); assumed
target_pct: 1.0           # %, every network: max |NN - analytic| < target_pct of max |analytic| over its box; paper
run_dir: null             # null: Hydra's run directory (runs/train/<time>)
export: true              # write the exported networks when training completes
export_dir: null          # null: checkpoints/ (what the estimators load); in a multirun: <job dir>/export
resume: false             # true: resume from last.ckpt of run_dir, else of the newest run beside it
ckpt_path: null           # a Lightning checkpoint to resume from; "last" is the same as resume=true
stop_after_epochs: null   # epochs, stop (resumable, no export) after this many; null: all phases
figure_every_n_epochs: 1000  # epochs between TensorBoard figures (always also at the end); 0: end only; assumed

callbacks:
  checkpoint:
    _target_: lightning.pytorch.callbacks.ModelCheckpoint
    monitor: val/best_max_err_pct   # %, worst network's best validation max error (what is exported)
    mode: min
    save_top_k: 1
    save_last: true                 # last.ckpt: what resume=true restarts from
    every_n_epochs: 50              # epochs between checkpoint writes, a multiple of trainer.check_val_every_n_epoch; assumed
    filename: best
    auto_insert_metric_name: false
  early_stopping:
    _target_: lightning.pytorch.callbacks.EarlyStopping
    monitor: val/best_max_err_pct   # same metric: stop when the worst network stops improving
    mode: min
    patience: 24                    # validation checks (x check_val_every_n_epoch epochs) without improvement; assumed
    min_delta: 0.0                  # %, improvement that counts; assumed
    stopping_threshold: null        # %, stop once every network is below this; null: run all phases
    check_finite: true

hydra:
  run:
    dir: runs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}
  job:
    chdir: false
