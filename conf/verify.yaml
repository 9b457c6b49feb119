# Verification of exported networks: python scripts/verify_surrogates.py [checkpoints=<folder>]
defaults:
  - vehicle: shrouded_fan
  - _self_

checkpoints: null         # folder with manifest.json; null: checkpoints/ (the shipped networks)
n_samples: 100000         # fresh uniform points per box, at least 100,000; issue #3
grid_points: 401          # per axis, dense grid over each box; assumed
seed: 20240601            # -, a seed training never uses (training: data.seed*1009 + 1..6); assumed
target_pct: 1.0           # %, max |NN - analytic| / max |analytic| per network; paper
zero_tol: 1.0e-15         # -, max |value| below which a coefficient is zero by symmetry; assumed
threads: 2                # -, torch threads; assumed
near_op:                  # region reported separately (the estimators fly here)
  alpha_halfwidth_deg: 15.0   # deg, around the reference alpha; assumed
  k: [1.2, 1.8]               # -; assumed
  gamma_halfwidth: 0.05       # -, around the reference gamma; assumed
schedule:                 # the operating-point schedule (conf/schedule/level.yaml) against direct trims between its nodes
  speeds_mps: [1.25, 8.75, 18.75, 26.25, 33.75, 43.75]  # m/s, midpoints of the 2.5 m/s node spacing; assumed
  climbs_mps: [-3.0, -1.0, 0.0, 2.0, 4.5]                # m/s, between the tabulated climbs (clipped to those of each speed); assumed
  sideslips_deg: [-9.0]         # deg, horizontal sideslips beta_h of the direct sideslip trims, at every speed and climb above (the schedule turns the beta = 0 trims: conf/schedule/level.yaml sideslip); assumed: the 5 m/s crosswind flight of conf/envelope.yaml flies -8.9 deg; one value (+6 s a run; both signs and larger beta in tests/test_schedule_sideslip.py)
  target_pct: 0.5         # %, max |scheduled - direct| / max |value over the table| per quantity; assumed (measured worst 0.23 %, Delta at 1.25 m/s)

hydra:
  run:
    dir: runs/verify/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
