# TensorBoard event files in <run dir>/tb (tensorboard --logdir <run dir>/tb).
_target_: lightning.pytorch.loggers.TensorBoardLogger
name: tb
version: ""               # no version_N sub-folder: one run, one folder
default_hp_metric: false  # hp/test_max_err_pct is logged with the hyper-parameters at the end
