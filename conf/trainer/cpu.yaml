# Lightning Trainer (max_epochs is set from the optimizer phases).
_target_: lightning.pytorch.Trainer
accelerator: cpu          # the networks are tiny: per-op overhead, not flops, dominates on a GPU; assumed
devices: 1
precision: 64-true        # float64 throughout: L-BFGS/LM line searches need it at losses ~1e-10; assumed
check_val_every_n_epoch: 25  # epochs between validations (selection, early stopping, scalars); assumed
log_every_n_steps: 1      # steps; metrics are only logged at validation epochs anyway
num_sanity_val_steps: 0   # no sanity validation (it would count as a selection point)
enable_progress_bar: false  # one line per epoch would flood the log (950 epochs)
enable_model_summary: false
max_epochs: null          # set by train() from optimizer.phases (use stop_after_epochs to stop early)
