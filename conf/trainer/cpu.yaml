# Lightning Trainer (max_epochs is set from the optimizer phases).
_target_: lightning.pytorch.Trainer
accelerator: cpu
devices: 1
precision: 64-true        # float64 throughout: L-BFGS line searches need it at losses ~1e-8; assumed
check_val_every_n_epoch: 25  # epochs between validations (selection, early stopping, scalars); assumed
log_every_n_steps: 1
num_sanity_val_steps: 0
enable_progress_bar: false
enable_model_summary: false
max_epochs: null          # set by train() from optimizer.phases (use stop_after_epochs to stop early)
