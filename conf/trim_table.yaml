# python scripts/trim_table.py : level trim from hover to 40 m/s, with stability
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - _self_

speeds_mps: [0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
altitude_m: 100.0
verbose: false

hydra:
  run:
    dir: runs/trim_table/${now:%Y-%m-%d_%H-%M-%S}
