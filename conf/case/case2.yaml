# Case 2 (paper Fig. 5, Table 2): vertical mean wind with vertical Dryden turbulence.
name: case2
description: "<wg> = -1 m/s with Dryden turbulence on w only, sigma_z = 0.2 m/s, L = 100 m (paper Fig. 5)"
duration_s: 50.0          # s; assumed (the paper gives none)
speed_mps: 30.0
altitude_m: 100.0
seed: 0
window_s: [10.0, null]    # s, averaging window of Table 2 (null: to the end); assumed: after the 10 s transient
wind:
  mean_mps: [0.0, 0.0, -1.0]   # Table 2 nominal (the text's +1 is the up-direction: an updraft)
  turbulence: {sigma_mps: [0.0, 0.0, 0.2], scale_m: [100.0, 100.0, 100.0]}
