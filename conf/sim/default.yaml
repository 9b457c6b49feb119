# Closed-loop integration and flight-envelope limits.
dt_s: 0.005               # s, fixed RK4 step (200 Hz); fastest closed-loop pole ~ -120 1/s needs <= 0.02 s; assumed
wind_sample_s: 0.0025     # s, grid of the wind record (turbulence drawn on it, then taken at the RK4 half steps): a flight at another dt sees the same wind; null = dt/2; assumed
log_rate_hz: 100.0        # Hz, logged sample rate; paper-like sensor rate, assumed
max_attitude_deg: 80.0    # deg, |phi| and |theta| limit of the envelope; issue spec
airspeed_range_mps: [0.0, 45.0]  # m/s, airspeed envelope; issue spec
plan:                     # limits of a case's flight plan (flight/plan.py); a plan beyond them is refused
  max_bank_deg: 30.0      # deg, trimmed |phi| in a turn; assumed (a 90 deg turn at 25 m/s in 15 s banks ~15 deg)
  max_pitch_deg: 50.0     # deg, trimmed |theta|; assumed (level trim at 45 m/s pitches -44.7 deg, vehicle/trim.py)
  max_accel_mps2: 2.0     # m/s^2, |speed ramp| between two points; assumed (~0.2 g)
  max_yaw_rate_dps: 15.0  # deg/s, |heading ramp|; assumed (bank ~33 deg at 40 m/s)
  max_climb_mps: 5.0      # m/s, |climb rate| of a point; assumed
  node_speed_mps: 1.0     # m/s of speed between trim nodes of a ramp; assumed (reference interpolated between)
  node_heading_deg: 5.0   # deg of heading between trim nodes; assumed
  node_climb_mps: 0.5     # m/s of climb rate between trim nodes; assumed
  settle_s: 5.0           # s after a ramp's end before its tracking error is scored (summary.json); assumed
  goal_speed_mps: 1.0     # m/s, |speed error| goal after each ramp (settle_s on); issue 11
  goal_heading_deg: 3.0   # deg, |heading error| goal after each ramp; issue 11
  blend_s: 1.0            # s, the reference moves from one segment's trim to the next over this time (no step in theta/phi_ref); assumed
