# Case 3 (paper Fig. 6, Table 3): 3-D mean wind with Dryden turbulence on all axes.
name: case3
description: "<ug> = <vg> = 1, <wg> = -1 m/s, sigma = 0.2 m/s on all axes, L = 100 m (paper Fig. 6)"
duration_s: 50.0          # s; assumed (the paper gives none)
speed_mps: 30.0
altitude_m: 100.0
seed: 0
window_s: [10.0, null]    # s, averaging window of Table 3 (null: to the end); assumed: after the 10 s transient
wind:
  mean_mps: [1.0, 1.0, -1.0]
  turbulence: {sigma_mps: [0.2, 0.2, 0.2], scale_m: [100.0, 100.0, 100.0]}
