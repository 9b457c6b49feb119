# Fixed-interval wind smoother (issue 12): iterated RTS smoother over the accelerometer-aided
# filter (src/rotorwind/estimation/smoother.py). Offline logs: the best estimate a log allows.
# Measurement z = g_NN(x_meas, u, w) + v, R = sigma_a^2 I + J_x Sigma_x J_x^T (Sigma_x from the sensor config).
name: smoother
accel_sigma_mps2: ${sensors.accel_sigma_mps2}  # m/s^2, accelerometer noise std; paper (from the sensor config)
state_noise_in_R: true    # add J_x Sigma_x J_x^T to R (the measured state's noise seen through g); issue 12 (prototype: w_g 2-sigma coverage 0.87 -> 0.92 with it)
wind_model: auto          # auto (the log's likelihood picks among tuning.models by BIC) | random_walk | integrated_random_walk | gauss_markov | dryden
tune: true                # choose the wind model's constants by the log's innovation likelihood (no truth); false: wind_params as given
# Parameters per model (natural units), the tuning's starting point or, with tune: false, the values used:
#   random_walk / integrated_random_walk: q_u, q_v, q_w  [m^2/s^3] / [m^2/s^5], white-noise intensity of w' / w''
#   gauss_markov: sigma_u, sigma_v, sigma_w [m/s], T [s], q_mean [m^2/s^3] (random-walk mean under the Gauss-Markov part)
#   dryden: sigma_u, sigma_v, sigma_w [m/s], L [m] (tau = L / V), q_mean [m^2/s^3]
wind_params:              # assumed starting points (order-of-magnitude: 0.2 m/s turbulence, L = 100 m as MODELING.md s.7)
  random_walk: [1.0e-3, 1.0e-3, 1.0e-3]
  integrated_random_walk: [1.0e-3, 1.0e-3, 1.0e-3]
  gauss_markov: [0.2, 0.2, 0.2, 5.0, 1.0e-4]
  dryden: [0.2, 0.2, 0.2, 100.0, 1.0e-4]
tuning:
  models: [random_walk, integrated_random_walk, dryden]  # candidates of wind_model: auto; assumed (gauss_markov is the Dryden u-form on every axis: left out for time)
  block_samples: 10       # samples per tuning pseudo-measurement (wind taken constant over it: 0.1 s at 100 Hz); assumed (speed: a tenth of the full-rate filter)
  grid_points: 5          # grid values per coordinate and pass (odd); assumed
  passes: 5               # coordinate-grid passes; assumed (spans 1.5 -> 0.09 decades)
  span_decades: 1.5       # initial half-width of each coordinate's grid [log10]; assumed
  shrink: 0.5             # span factor per pass; assumed
linearisation_chunk_samples: 20000  # samples per batched torch linearisation call; assumed (memory only: ~0.1 GB per call)
kernel: auto              # auto | torch: g, J_w, J_x of the linearisation. auto: the compiled (numba) network accelerometer model of estimation/vt_kernel.py, two forward-mode passes (duals on the relative velocity, then on the rates; the attitude's columns in closed form; estimation/accel_linearise.py) where it reproduces the torch model, else torch autograd. Speed only: J_x, J_w within 1e-12 relative of autograd (tests/test_accel_linearise.py); docs/profile.md
linearisation_passes: 3   # passes linearised at the previous pass's wind (Gauss-Newton); measured on dev flights: max change 1.4 / 0.03 / 8e-5 m/s per pass
tuned_passes: 1           # passes at whose linearisation the likelihood (re)chooses the wind model (1: once, at w = 0); measured on case-5-like dev flights: 2 moved the 2-sigma coverage by <= 0.05 and rmse by < 1 %, so not worth its second search
initial_wind_sigma_mps: 3.0         # m/s, prior std of the initial (mean) wind; assumed (a few m/s: the cases' winds are 0-2 m/s)
initial_wind_rate_sigma_mps2: 1.0   # m/s^2, prior std of the initial wind slope (integrated_random_walk); assumed (a_MAX of the VT, paper)
airspeed_floor_mps: 5.0   # m/s, floor of the airspeed that sets the Dryden time scale; as the simulator's frozen-turbulence floor (flight/wind.py)
joint:                    # stage 2: the wind smoothed together with the body states u..r (smoother.py), linearised at the previous pass
  passes: 1               # Gauss-Newton passes of the state-and-wind smoother (0: off, the wind-only smoother alone); tuned on the tuning set with presmooth_s (docs/tuning.md): 1 pass at the averaged state J 0.1220 m/s, 2 passes at the raw state 0.1223, at half the time
  presmooth_s: 0.05        # s, centred moving average of the measured state that pass 1 is linearised at (0: the measured state; the odd sample count nearest below presmooth_s/dt + 1, 5 at 100 Hz); tuned on the tuning set (100 Hz logs): 5 samples -> J 0.1220, 11 -> 0.1222 m/s (1 pass)
  velocity_sigma: 0.001   # m/s^2/sqrt(s), model-error noise of the velocity equations; tuned on the tuning set (docs/tuning.md, "smoother joint stage": grid 0.001/0.00316/0.01, J 0.1223 m/s against 0.1325 without the stage)
  angle_sigma: 1.0e-4     # rad/s/sqrt(s), of the Euler-angle kinematics (exact but for the Euler step); assumed
  rate_sigma: 0.00316     # rad/s^2/sqrt(s), model-error noise of the moment equations; tuned on the tuning set (same grid 0.001/0.00316/0.01; flat: 0.1223-0.1233 m/s)
  prior_factor: 10.0      # -, prior std of the initial body states in units of their sensor std; assumed (broad: the first measurement sets them)
model_error_std_mps: [0.0, 0.014, 0.004]  # m/s, model-error std per NED component added in quadrature to the error bars (a bias of the networks no likelihood sees); tuned on the tuning set (docs/tuning.md: per component the smallest value whose pooled 2-sigma coverage over the 8 flights is >= 0.95; without it 0.954 / 0.940 / 0.901)
