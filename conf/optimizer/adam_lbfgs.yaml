# Phases run in order, each with its own optimiser (_partial_: bound to the parameters later).
# Adam (minibatch) brings every network into a good basin cheaply; L-BFGS on the MSE (full batch)
# then converges far further per second; the last phase minimises mean |e|^4, which trades RMS
# error for max error (the target is a max error): it halves the max errors in our tests.
# BatchedLBFGS runs one independent L-BFGS per network (own history and line search).
chunk_size: 10000         # points per forward/backward chunk of a full-batch evaluation (cache); assumed
phases:
  adam:
    epochs: 100           # passes over the training set; assumed
    batch_size: 4096      # pairs per Adam step (10 steps per epoch); assumed
    loss_power: 2         # -, mean squared error; assumed
    optimizer:
      _target_: torch.optim.Adam
      _partial_: true
      lr: 1.0e-2          # initial learning rate; assumed
    scheduler:
      _target_: torch.optim.lr_scheduler.CosineAnnealingLR
      _partial_: true
      T_max: ${..epochs}  # epochs, cosine decay over the phase
      eta_min: 1.0e-4     # final learning rate; assumed
  lbfgs_mse:
    epochs: 750           # L-BFGS iterations (one per epoch, full batch); assumed
    batch_size: null
    loss_power: 2         # -, mean squared error
    optimizer:
      _target_: rotorwind.surrogate.optim.BatchedLBFGS
      _partial_: true
      history_size: 50    # curvature pairs per network; assumed
  lbfgs_l4:
    epochs: 1250          # L-BFGS iterations; assumed
    batch_size: null
    loss_power: 4         # -, mean |e|^4: pushes down the worst points; assumed
    optimizer:
      _target_: rotorwind.surrogate.optim.BatchedLBFGS
      _partial_: true
      history_size: 50    # assumed
  lm_l4:
    epochs: 0             # Levenberg-Marquardt iterations on mean |e|^4 (one per epoch); 0: off
    batch_size: null
    loss_power: 4
    optimizer:
      _target_: rotorwind.surrogate.optim.BatchedLevenbergMarquardt
      _partial_: true
      damping: 1.0e-2     # initial lambda, relative to mean(diag A); assumed
