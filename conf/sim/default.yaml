# Closed-loop integration and flight-envelope limits.
dt_s: 0.005               # s, fixed RK4 step (200 Hz); fastest closed-loop pole ~ -120 1/s needs <= 0.02 s; assumed
log_rate_hz: 100.0        # Hz, logged sample rate; paper-like sensor rate, assumed
max_attitude_deg: 80.0    # deg, |phi| and |theta| limit of the envelope; issue spec
airspeed_range_mps: [0.0, 45.0]  # m/s, airspeed envelope; issue spec
