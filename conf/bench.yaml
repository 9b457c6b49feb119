# python scripts/bench.py hydra.run.dir=DIR  (what `make bench` runs)
defaults:
  - vehicle: shrouded_fan
  - controller: lqr
  - sim: default
  - sensors: paper
  - case: case3           # a 50 s flight logged at 100 Hz
  - estimator@vt: vt
  - estimator@ekf: ekf
  - estimator@ekf_accel: ekf_accel
  - estimator@smoother: smoother
  - paper: numbers       # timing.ekf_over_vt: the paper's EKF/VT ratio, recorded beside ours
  - _self_

repeats: 3                # runs per figure; the median is reported
batch_flights: 1000       # flights in the batched-VT figure (noise re-drawn per flight)
sim_batch_flights: 1000   # flights in the batched-simulation figure (wind seed case.seed + i)
sim_batch_duration_s: 5.0 # s per flight there: a rate (steps/s), so 5 s of the 50 s flight do
checkpoints: null
coefficients: networks
threads: 1                # torch threads (1 is fastest for these tiny ops; see README)
verbose: false
# Issue 14's goals, recorded beside the figures in bench.json (source: issue 14, set for the
# 2-core machine on case 3, 50 s at 100 Hz).  Seconds, or flight-steps per second; the ratios
# are dimensionless (smoother <= 2x the EKF's time, ekf_accel <= 1x, EKF >= 3x the VT's).
goals:
  sim_s: 1.0
  vt_s: 0.25
  ekf_s: 1.0
  ekf_over_vt_min: 3.0
  smoother_over_ekf_max: 2.0
  ekf_accel_over_ekf_max: 1.0
  vt_batch_flight_steps_per_s: 250000
  sim_batch_flight_steps_per_s: 100000

hydra:
  run:
    dir: runs/bench/${now:%Y-%m-%d_%H-%M-%S}
