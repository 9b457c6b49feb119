# Operating-point schedule of the estimators' network vehicle model (issue 11, item 1;
# src/rotorwind/surrogate/schedule.py): level trims of the analytic model at these airspeeds,
# interpolated per sample by a cubic spline in the sample's airspeed.
speeds_mps: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0, 37.5, 40.0, 42.5, 45.0]  # m/s, nodes over the envelope 0-45 m/s (issue 11); assumed, spacing checked against direct trims at the midpoints (verify_surrogates.py, tests/test_schedule.py)
altitude_m: 100.0         # m, trim altitude; paper (the density is constant: the table does not depend on it)
derivative_step: 1.0e-5   # -, centred-difference step of the rotor derivatives (p/Omega, rad); as conf/data/paper.yaml derivative_step, so the 30 m/s node equals the networks' stored derivatives
