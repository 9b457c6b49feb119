# python scripts/bench.py hydra.run.dir=DIR  (what `make bench` runs)
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - case: case3           # a 50 s flight logged at 100 Hz
  - estimator@vt: vt
  - estimator@ekf: ekf
  - paper: numbers       # timing.ekf_over_vt: the paper's EKF/VT ratio, recorded beside ours
  - _self_

repeats: 3                # runs per figure; the median is reported
batch_flights: 1000       # flights in the batched-VT figure (noise re-drawn per flight)
checkpoints: null
coefficients: networks
threads: 1                # torch threads (1 is fastest for these tiny ops; see README)
verbose: false

hydra:
  run:
    dir: runs/bench/${now:%Y-%m-%d_%H-%M-%S}
