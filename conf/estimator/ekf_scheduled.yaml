# Scheduled extended Kalman-Bucy filter (paper, discussion after Fig. 8; src/rotorwind/estimation/ekf_scheduled.py):
# K tabulated a priori over airspeed and altitude (level trims of the filter's model f_NN in zero wind), bilinear in
# flight at the current estimate; no Jacobian or Riccati solve during the flight.
# Every other setting is the refreshed filter's (conf/estimator/ekf.yaml, composed below, so its tuning propagates):
# the same V, Q_w, Q_x, R, Jacobian and solver keys; its refresh_* keys and initial_wind_sigma_mps (the refreshed filter's start-up) are not used by this filter.
defaults:
  - ekf
  - _self_

name: ekf_scheduled
schedule:
  airspeed_range_mps: [20.0, 40.0]  # m/s, airspeed span of the table; assumed (the paper names the schedule variables, not the range): the cases fly at 30 m/s with winds <= 2 m/s
  airspeed_nodes: 9                 # nodes on that span (2.5 m/s spacing); assumed
  altitude_range_m: [50.0, 150.0]   # m, altitude span of the table; assumed: the cases start at 100 m and lose <= ~15 m
  altitude_nodes: 3                 # nodes on that span (50 m spacing); assumed. The model's density is fixed (conf/vehicle), so K is flat in h
  out_of_table: clamp               # clamp (edge gain; counted per flight and warned once) | error (stop with the time and value); assumed: clamp, as a real scheduled filter would hold its edge gain
