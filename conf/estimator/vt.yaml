# Variational technique (paper Eqs. 18-28, MODELING.md s.9). Default co-state form chosen by the
# case-1 step-response comparison (docs/vt_forms.md).
name: vt
a_max_mps2: 1.0           # m/s^2, maximum wind acceleration; paper
accel_sigma_mps2: ${sensors.accel_sigma_mps2}  # m/s^2, R = sigma^2 I; paper (from the sensor config)
costate: leaky            # literal | leaky | algebraic (MODELING.md s.9); tuned on the tuning set, docs/tuning.md (study vt_realistic: the best five trials leaky, algebraic 0.32-1.36 m/s, literal 1.05 m/s)
leak_time_s: 0.0587        # s, leak time constant of the leaky co-state; tuned on the tuning set, docs/tuning.md (study vt_refine_realistic: 0.0587 s with kappa 179; was 0.2 s, chosen on the case-1 step)
algebraic_gain: 0.01      # lam = gain * G for the algebraic form; assumed
solver: auto              # auto (parallel below auto_batch flights, else sequential) | parallel (Newton waveform relaxation, same result) | sequential
auto_batch: 8             # flights from which "auto" runs the sequential solver; measured (B=10: parallel 5.9 s, see README)
window_samples: 5001       # samples in the parallel solver's sliding window; assumed (speed only: with the relinearisation after the first sweep the window converges as a whole, ~7 sweeps; case 3 (5001 samples), one process, loaded machine: 800 -> 50 sweeps, 5001 -> 7 sweeps, 0.40x the old solver's time; was 800 (100 / 200 / 400 / 800 -> 1.59 / 0.87 / 0.56 / 0.46 s, old solver))
tol_mps: 1.0e-7           # m/s, parallel-solver convergence (largest change of a sweep); assumed (speed only: the change falls ~2 decades a sweep, so what is left is ~1e-9; case 3: 1e-11 -> 7 sweeps, 1e-9 -> 6, 1e-7 -> 5, wind within 4e-12 / 4e-12 / 5.4e-10 m/s of the old solver at 1e-11; tests/test_vt_solver.py)
use_true_state: ${sensors.vt_uses_true_state}  # paper: all states observable exactly for the VT
missing_true_state: measured  # a log without the true state (CSV, Parquet, real flight): measured (fall back, logged; estimate.npz records state_used) | error (refuse)
metric: gauss_newton      # gradient (paper: lam' = J^T R^-1 r) | gauss_newton (lam' = kappa K^-1 J^T R^-1 r, beyond the paper); tuned on the tuning set, docs/tuning.md (study vt_refine_realistic)
gauss_newton_gain: 179.0  # kappa of the gauss_newton metric [1/(m s)]; tuned on the tuning set, docs/tuning.md (study vt_refine_realistic; was 20, chosen on the case-1 step)
batch_network_dtype: float32  # float32 | float64: the networks' float type in the sequential (batched, >= auto_batch flights) solver only; the single-flight solver is always float64 (bit-identical). Speed only, measured: 1000 flights x 1 s, same process (python -m rotorwind.evaluation.vt_batch_ab), CPU time 0.76-0.85x (each flight on its own measured state) / 0.92-0.98x (copies on one true state), three runs; wind within 1.4e-5 m/s of float64 (window means 5.6e-6) on the five cases and the envelope flights (docs/profile.md, "Batched VT"; docs/vt_float32_accuracy.json), under 1/250 of the 0.004 m/s allowed (a tenth of the smallest bar)
kernel: auto                 # auto | torch: the vehicle model of both solvers. auto: the compiled (numba) network accelerometer model of estimation/vt_kernel.py (g and its wind Jacobian in forward mode) where it reproduces the torch model (network loads with two-hidden-layer networks; g and J within 1e-13 of autograd, winds within 1e-14 m/s of the torch path, tests/test_vt_kernel.py), else torch. Speed only: docs/profile.md ("Compiled VT model")
