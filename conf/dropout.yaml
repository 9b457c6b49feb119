# python scripts/dropout.py : a sensor dropout in the middle of a flight, with and without it
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - case: case3
  - estimator@vt: vt
  - estimator@ekf: ekf
  - _self_

gap_s: [24.5, 25.5]       # s, every measurement NaN inside (issue 6: 1 s in the middle of case 3)
after_s: 1.0              # s after the gap's end where the "after the gap" mean starts; assumed
checkpoints: null
coefficients: networks
verbose: false

hydra:
  run:
    dir: runs/dropout/${now:%Y-%m-%d_%H-%M-%S}
