# Training data of the twelve coefficient networks (MODELING.md s.5).
seed: 0                   # -, sampling seed of every split; assumed
n_train: 40000            # (alpha, k) and (alpha, gamma) pairs drawn uniformly per box; paper
n_val: 10000              # pairs per box for early stopping and per-network selection; assumed
n_test: 20000             # held-out pairs per box, never used in training or selection; assumed
grid_points: 201          # per axis, dense held-out grid over each box (edges included); assumed
box:
  alpha_deg: [-90.0, 90.0]  # deg, angle of attack, both boxes; paper
  k: [0.0, 2.0]             # -, shroud velocity parameter; paper
  # -, rotor advance ratio V/(Omega R).  Paper: (-0.5, 0.5).  Assumed (-0.3, 0.3): beyond
  # |gamma| ~ 0.43, near alpha = +-81 deg (steep descent), the analytic rotor model's momentum
  # equation has three inflow roots and its coefficients jump (C_zT by ~27 % of its max), which
  # no continuous network fits to 1 %; see docs/surrogates.md.  0.3 (52 m/s) covers the 45 m/s
  # flight envelope (gamma 0.26).
  gamma: [-0.3, 0.3]
reference:                # where the rotor's reference controls and constant derivatives are taken
  speed_mps: 30.0         # m/s, level trim of the analytic model; paper's flight condition
  altitude_m: 100.0       # m; paper
derivative_step: 1.0e-5   # -, centred-difference step of the rotor derivatives (p/Omega, rad); assumed
zero_tol: 1.0e-15         # -, a coefficient with max |value| below this is zero by symmetry; assumed
convergence_check: true   # refuse data where one more inflow Newton iteration moves the rotor model (not converged)
near_op:                  # region of the error report "near the operating point"
  alpha_halfwidth_deg: 15.0   # deg, around the reference alpha; assumed
  k: [1.2, 1.8]               # -, shroud k range flown at the reference speed; assumed
  gamma_halfwidth: 0.05       # -, around the reference gamma; assumed
