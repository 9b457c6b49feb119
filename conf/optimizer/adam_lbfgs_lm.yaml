# Phases run in order, each with its own optimiser (_partial_: bound to the parameters later);
# a phase with 0 epochs is skipped.  Why this schedule (docs/surrogates.md):
# - Adam on minibatches brings every network into a good basin cheaply;
# - L-BFGS on the MSE (full batch) converges much further per second from there; BatchedLBFGS
#   runs one independent L-BFGS per network (own history, own line search);
# - Levenberg-Marquardt on mean |e|^4 (Gauss-Newton / IRLS, full batch) polishes: the 4th power
#   weights the worst points (the target is a max error) and the exact Gauss-Newton matrix of
#   each 501-parameter network converges where L-BFGS stalls (worst held-out error: 0.96 %
#   after 1250 more L-BFGS iterations on |e|^4, 0.40 % after 50 LM iterations, 0.17 % after 100).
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
    epochs: 0             # L-BFGS iterations on mean |e|^4; 0: off (LM below does it better); assumed
    batch_size: null
    loss_power: 4         # -, mean |e|^4
    optimizer:
      _target_: rotorwind.surrogate.optim.BatchedLBFGS
      _partial_: true
      history_size: 50    # assumed
  lm_l4:
    epochs: 100           # Levenberg-Marquardt iterations (one per epoch, full batch); assumed
    batch_size: null
    loss_power: 4         # -, mean |e|^4 (IRLS weights e^2); assumed
    optimizer:
      _target_: rotorwind.surrogate.optim.BatchedLevenbergMarquardt
      _partial_: true
      damping: 1.0e-2     # -, initial lambda relative to mean(diag A); assumed
      increase: 5.0       # -, lambda factor after a rejected step; assumed
      decrease: 3.0       # -, lambda divisor after an accepted step; assumed
      max_tries: 8        # -, damping increases per iteration before giving up; assumed
