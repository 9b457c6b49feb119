# One vehicle through the whole pipeline (issue 11, item 5):
#   python scripts/vehicle_pipeline.py [vehicle=NAME] [case=NAME] [case.duration_s=S] [out_dir=DIR]
#       [hydra.searchpath=[file://DIR]]
# trim at speed_mps -> training data + training (scripts/train.py) -> verification
# (scripts/verify_surrogates.py) -> a flight (scripts/simulate.py) -> estimation (scripts/estimate.py),
# every stage its own run of the shipped script with the same vehicle; summary: out_dir/pipeline.json.
defaults:
  - vehicle: small_fan    # conf/vehicle/NAME.yaml, or DIR/vehicle/NAME.yaml of a user folder on hydra.searchpath
  - controller: lqr       # for the trim check's stability (the flight uses simulate.yaml's own)
  - case: case3           # the wind flown (at speed_mps): conf/case/ or a user folder; case.* edits are passed on
  - _self_

# m/s, level cruise: the rotor networks' reference point (data.reference.speed_mps) and the
# flight's speed.  small_fan: 25 m/s, where its shroud velocity parameter k = 1.48 equals the
# shipped vehicle's at its 30 m/s (1.47; at 30 m/s the small fan flies at theta = -25 deg, not
# -20); assumed.  shrouded_fan: 30 (paper).
speed_mps: 25.0
altitude_m: 100.0         # m, flight and reference altitude; paper
estimators: [vt, ekf]     # one scripts/estimate.py run each
target_pct: 1.0           # %, training and verification target per network; paper
# Where everything goes: checkpoints/ (the exported networks), train/, verify/, flight/,
# estimate_<name>/, pipeline.json.  Never the shipped checkpoints/ (refused).
out_dir: runs/vehicle_pipeline/${hydra:runtime.choices.vehicle}
train_overrides: []       # extra scripts/train.py overrides, e.g. ["+width_budget=reduced"] (quoted: an override in a list)
verify_overrides: []      # extra scripts/verify_surrogates.py overrides
simulate_overrides: []    # extra scripts/simulate.py overrides (e.g. ["sensors.accel_sigma_mps2=0"])
estimate_overrides: []    # extra scripts/estimate.py overrides (e.g. ["score_from_s=5"] for a short flight)
verbose: false

hydra:
  run:
    dir: ${out_dir}
  job:
    chdir: false
