# Closed-loop integration and flight-envelope limits.
dt_s: 0.01                # s, fixed RK4 step (100 Hz): the fastest closed-loop pole, ~ -126 1/s, gives |lambda dt| = 1.26, inside RK4's stability region (2.79); measured against 0.005 s (python -m rotorwind.flight.step_study OUT.json 20, same wind): max |state diff| over the five 50 s cases 1.5e-4 m/s (u, case 3), 3e-5 rad/s, 1e-3 m, accel 1e-3 m/s^2; every VT/smoother paper check on the 20 s cases moved by <= 1.6e-5 of its bar (case 2 VT |<wg> err| 4.7e-7 m/s); issue 14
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
