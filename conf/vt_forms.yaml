# python scripts/vt_forms.py hydra.run.dir=DIR : case-1 step response of each VT co-state form
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - case: case1
  - estimator@forms.literal: vt_literal
  - estimator@forms.leaky: vt_leaky
  - estimator@forms.algebraic: vt_algebraic
  - estimator@forms.gauss_newton: vt_gauss_newton
  - _self_

noise_free: true          # also fly case 1 with noise-free sensors (the paper's apparent setting)
checkpoints: null
coefficients: networks
verbose: false

hydra:
  run:
    dir: runs/vt_forms/${now:%Y-%m-%d_%H-%M-%S}
