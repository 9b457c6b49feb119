# LQR stability augmentation (paper Eqs. 13-17 and the text after them).
q_u: 0.0                  # weight on u; paper: Q_w11 = 0
q_vw_times_vref: 1.0      # Q_w22 = Q_w33 = this / V_REF [s/m]; paper: 1/V_REF (V_REF = trim speed)
q_angles_rates: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]  # phi, theta, psi [1/rad^2], p, q, r [s^2/rad^2]; paper: 1
r_controls: [1.0, 1.0, 1.0, 1.0]  # dA, dB, dC, dP [1/rad^2]; paper: R_w = I
reschedule_threshold: 0.10  # relative drift that triggers re-linearisation; paper: 10 %
rate_ref_factor: 0.01     # rate reference = this * V_f / D [rad/s]; paper
