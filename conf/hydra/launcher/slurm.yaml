# SLURM cluster runs through hydra-submitit-launcher: python scripts/evaluate.py -m hydra/launcher=slurm ...
defaults:
  - submitit_slurm

timeout_min: 30           # min per job; a five-case evaluation takes ~2 min on one core
cpus_per_task: 1
mem_gb: 4
tasks_per_node: 1
nodes: 1
partition: null           # set for your cluster
array_parallelism: 64
