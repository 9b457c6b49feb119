# Operating-point schedule of the estimators' network vehicle model (issue 11, item 1;
# src/rotorwind/surrogate/schedule.py): steady straight trims of the analytic model at these
# airspeeds and climb rates, interpolated per sample in its airspeed (cubic spline) and angle of
# attack (polynomial through the climb trims of each speed).
speeds_mps: [0.0, 2.5, 5.0, 7.5, 10.0, 12.5, 15.0, 17.5, 20.0, 22.5, 25.0, 27.5, 30.0, 32.5, 35.0, 37.5, 40.0, 42.5, 45.0]  # m/s, nodes over the envelope 0-45 m/s (issue 11); assumed, spacing checked against direct trims between the nodes (verify_surrogates.py, tests/test_schedule.py)
climb_points: 5           # -, odd: trims per speed, climb rates evenly spaced in [-top, top] with the level trim in the middle (1: level trims only, airspeed-only schedule); assumed, chosen by measurement (docs in the module)
climb_max_mps: 5.0        # m/s, top = min(climb_max, V sin(path_angle_max)); assumed (the envelope of climbs and descents flown)
path_angle_max_deg: 20.0  # deg, caps the tabulated climb at low speed; assumed
delta_against: coefficient_set  # coefficient_set: Delta = analytic rotor at the trim - the coefficient set's rotor there (also takes out the networks' error along the trims) | analytic: - the analytic rotor at the networks' reference controls (surrogate error left in); chosen by measurement (see the module)
altitude_m: 100.0         # m, trim altitude; paper (the density is constant: the table does not depend on it)
derivative_step: 1.0e-5   # -, centred-difference step of the rotor derivatives (p/Omega, rad); as conf/data/paper.yaml derivative_step, so the level 30 m/s trim's derivatives equal the networks' stored ones
sideslip: wind_frame      # wind_frame: the rates and cyclic are turned into the in-plane wind frame (by -beta_h) before the terms, and the terms' loads back to body axes, so the schedule holds at any sideslip (the rotor model is axisymmetric: a trim at sideslip beta is the level trim turned by beta, measured to 1e-13, docs in the module) | body_fixed: the trim cyclic's and the deviations' loads fixed in body axes (right at beta = 0 only: ~0.013 m/s of v_g bias per m/s of crosswind in the moment-equation estimators); chosen by measurement (issue 11, crosswind flights of conf/envelope.yaml)
