# Measurement noise of the paper's simulations (MODELING.md section 8). Every value: unit, source.
# The paper calls these numbers the elements of R and also "standard deviations": they are
# simulated as standard deviations sigma, and the estimators use R = sigma^2.
accel_sigma_mps2: 0.05      # m/s^2, accelerometer (body-axis specific force), each axis; paper, Results section (VT)
velocity_sigma_mps: 0.1     # m/s, u, v, w; paper, Results section (KF, C = I12)
angle_sigma_rad: 0.02       # rad, phi, theta, psi; paper, Results section (KF)
rate_sigma_radps: 0.03      # rad/s, p, q, r; paper, Results section (KF)
position_xy_sigma_m: 5.0    # m, x (north), y (east); paper, Results section (KF)
position_z_sigma_m: 50.0    # m, z (down); paper, Results section (KF)
vt_uses_true_state: true    # -, the VT reads the exact state, only the accelerometer is noisy; paper, Results section ("all states available")
