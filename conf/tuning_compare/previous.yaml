# The estimators' constants before the tuning study (chosen on the noise-free case-1 step, see
# git history of conf/estimator/vt.yaml and ekf.yaml at 577b9ce), kept only to compare them with
# the tuned ones on the tuning set: python -m rotorwind.tuning.compare (docs/tuning.md).
vt:
  costate: leaky
  leak_time_s: 0.2          # s
  metric: gauss_newton
  gauss_newton_gain: 20.0   # 1/(m s)
ekf:
  wind_model: random_walk
  wind_process_sigma: 2.0   # m/s/sqrt(s)
  state_process_sigma: [0.001, 0.001, 0.001, 1.0e-4, 1.0e-4, 1.0e-4, 0.3, 0.3, 0.3, 0.01, 0.01, 0.01]
