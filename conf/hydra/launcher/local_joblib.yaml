# Local parallel runs through hydra-joblib-launcher: one process per core of this 2-core machine.
defaults:
  - joblib

n_jobs: 2                 # worker processes; assumed = cores
backend: loky
prefer: processes
