# python scripts/evaluate.py duration_s=20 'estimators=[vt,ekf]' hydra.run.dir=runs/regression
# python scripts/regression_values.py results=runs/regression/results.json
# -> tests/data/five_cases.json, which tests/test_regression_cases.py replays (same overrides)
results: ???              # results.json of a scripts/evaluate.py run (its .hydra/overrides.yaml is replayed by the test)
out: tests/data/five_cases.json
metrics:                  # results.json keys stored per variant / case / estimator
  - mean_err_mps
  - rmse_mps
  - max_abs_err_mps
  - std_mps
  - final_mean_err_mps
  - w_overshoot_mps
  - w_settle_time_s
tolerance:                # |new - stored| <= abs + rel |stored|
  rel: 1.0e-4             # -, assumed: the runs are deterministic (fixed seeds, one thread; the parallel solvers converge to 1e-11), so only float reordering across machines may move them (~1e-12); a change of the physics or of a tuned default moves these errors by far more (e.g. the nn_model schedule moved the VT's steady error from 1e-6 to 1e-5 m/s, a 20 s flight's rmse by > 1e-3 relative)
  abs: 1.0e-6             # m/s (s for settling times), assumed: floor for values near zero (noise-free v_g errors are ~1e-6-1e-5 m/s)
  why: "deterministic runs: only float reordering may move them; any change of the physics or of a default trips"
verbose: false

hydra:
  run:
    dir: runs/regression_values/${now:%Y-%m-%d_%H-%M-%S}
  output_subdir: null
