# @package _global_
# Reduced training budget of the width sweep (docs/width_sweep.md): the whole sweep (7 widths,
# 2 jobs at a time, 1 thread each) in a few minutes on the 2-core reference machine.  Same data
# seed, same held-out test set and grid as the shipped training (conf/data/paper.yaml), so the
# errors of every budget are measured on the same points.
data:
  n_train: 10000          # pairs per box; assumed (paper and shipped training: 40000)
optimizer:
  phases:
    adam:
      epochs: 100         # passes over the training set; assumed (= shipped training)
      batch_size: 1024    # pairs per Adam step: 10 steps per epoch, 1000 steps as in the shipped training; assumed
    lbfgs_mse:
      epochs: 300         # L-BFGS iterations; assumed (shipped training: 750)
    lm_l4:
      epochs: 25          # Levenberg-Marquardt iterations; assumed (shipped training: 100)
