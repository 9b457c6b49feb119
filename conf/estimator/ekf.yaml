# Extended steady-state Kalman-Bucy filter (paper Eqs. 29-35, MODELING.md s.10).
# R = diag(sigma^2) of the sensor config (paper values); the process noises are the tuning.
name: ekf
turbulence_sigma_mps: [0.2, 0.2, 0.2]  # m/s, V = diag(sigma^2) of Eq. (33); paper uses the case's sigma (the evaluation passes it)
wind_model: random_walk   # random_walk | gauss_markov: process model of the wind states; assumed (not searched by the study, docs/tuning.md)
control_interpolation: linear  # controls between log samples in the RK4 step: linear (the samples of a control law that runs between them: the simulator's is part of its RHS) | hold (zero-order hold at the log rate, the previous filter); chosen on the tuning set (J realistic 0.4283 hold -> 0.4277 linear, noise-free 0.0879 -> 0.0872; docs/tuning.md)
wind_process_sigma: 0.0554  # m/s/sqrt(s), sqrt of the wind-state random-walk intensity; tuned on the tuning set, docs/tuning.md (study ekf_realistic, realistic sensors; was 2, chosen on the noise-free case-1 step)
wind_process_speed_exponent: 0.0  # n of the wind-state intensity q(V) = wind_process_sigma^2 (max(V, V_min) / V_ref)^n at the design airspeed V (estimation/ekf_model.py); 1: frozen turbulence (Taylor), whose along-path increments have intensity 2 sigma^2 V / L; 0: the paper's constant; chosen on the tuning set (J realistic 0.4277 at 0, 0.4299 at 1; noise-free 0.0872 / 0.0871; docs/tuning.md)
wind_process_ref_speed_mps: 30.0  # m/s, V_ref: the airspeed at which wind_process_sigma holds; the tuning set's median speed (its flights fly 25, 30, 35 m/s), where the study tuned it
wind_process_min_speed_mps: 10.0  # m/s, V_min: below it q stays at q(V_min) (near hover the wind's own evolution, not advection, sets its rate); assumed (the envelope's slowest level flight)
gauss_markov_time_s: 10.0 # s, correlation time of the gauss_markov wind model; assumed
state_process_sigma: [0.001, 0.001, 0.001, 1.0e-4, 1.0e-4, 1.0e-4, 0.00116, 0.00116, 0.00116, 0.01, 0.01, 0.01]  # model-error noise per state [unit/sqrt(s)]; rates (p q r): tuned on the tuning set, docs/tuning.md (study ekf_realistic; was 0.3, chosen on the noise-free case-1 step); velocities, angles, positions assumed (exact kinematics; > 0 keeps the Riccati problem stabilisable)
refresh_threshold: 0.05   # relative state drift that refreshes A, H, K; paper: 5 %
rate_ref_factor: 0.01     # rate reference = this * V_f / D [rad/s]; paper (as the LQR)
refresh_noise_floor: 3.0  # sensor sigmas: a state drift below this many sigmas of its sensor never refreshes (0: the paper's rule, which refreshes on rate noise every ~10 samples); assumed, 3 sigma = the usual significance level
jacobian: autograd        # autograd | central_difference (the paper's)
measurement_intensity: sigma2_dt  # R = sigma^2 dt (continuous equivalent of samples every dt) | sigma2 (R = sigma^2 literally)
solver: parallel          # parallel (Newton waveform relaxation on a sliding window, same result) | sequential (the reference)
window_samples: 250       # samples in the parallel solver's sliding window; speed only (same winds to 3e-13 m/s): chosen on the tuning set (8 flights x 2 rounds, realistic sensors, CPU s: 1000 16.6, 500 14.9, 250 11.9, 125 11.8; a shorter window re-evaluates fewer unconverged samples ahead of the front, docs/profile.md)
tol: 1.0e-11              # parallel-solver convergence, state change / max(1, |state|); assumed (speed only)
kernel: auto              # auto | torch: f_NN in the parallel solver's sweeps. auto: the compiled (numba) network model of estimation/ekf_kernel.py (values, forces and moments) where it reproduces the torch model, else torch (Jacobians and sequential steps stay torch). Speed only: x_dot within 1e-12 relative of the torch model, winds within 1e-9 m/s of the torch path (tests/test_ekf_kernel.py); docs/profile.md ("Compiled EKF family")
max_sweeps: 4             # parallel-solver sweeps without a committed sample before it steps on sequentially (e.g. deep in a long dropout); assumed (speed only)
initial_wind_sigma_mps: 0.25  # m/s, prior std of the initial wind estimate w_e(0) = 0: the start-up gains follow the Riccati differential equation from it until the wind error bar is within refresh_threshold of the steady one, then a steady refresh at the estimate (estimation/ekf_startup.py); 0: the paper's steady gain from t = 0; tuned on the tuning set (grid 0-3 m/s, best of both variants: J 0.532 -> 0.428 realistic, 0.418 -> 0.415 noise-free; docs/tuning.md)
initial_state: measurement  # measurement: x_e(0) = the first valid measurement | truth: the log's true x(0) when it has one (the paper's simulations; the evaluation sets it)
