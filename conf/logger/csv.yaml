# Plain CSV metrics in <run dir>/csv (no figures).
_target_: lightning.pytorch.loggers.CSVLogger
name: csv
version: ""
