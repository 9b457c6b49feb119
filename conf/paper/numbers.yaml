# The paper's own figures (MODELING.md s.11): what our results are set beside, and the bars
# the evaluation checks.  Source of each value in its comment.
table2:                   # case 2, paper Table 2 (mean values and standard deviations)
  nominal: {mean: [0.0, 0.0, -1.0], std: [0.0, 0.0, 0.2]}
  vt: {mean: [-1.43e-3, 1.6e-5, -0.9706], std: [0.0151, 4.66e-5, 0.169]}
  ekf: {mean: [8.4e-3, 1.4e-4, -0.9552], std: [0.0342, 2.1e-3, 0.151]}
table3:                   # case 3, paper Table 3
  nominal: {mean: [1.0, 1.0, -1.0], std: [0.2, 0.2, 0.2]}
  vt: {mean: [1.027, 0.977, -0.967], std: [0.176, 0.186, 0.150]}
  ekf: {mean: [0.9980, 0.9583, -0.9437], std: [0.178, 0.140, 0.153]}
case1:                    # paper text on Fig. 4
  max_ug_err_mps: {vt: 0.09, ekf: 0.11}
  max_vg_err_mps: {vt: 0.005, ekf: 0.005}
case2:                    # Table 2: |<w_est> - <w>| (2.9 % VT, 4.5 % KF of 1 m/s); issue bar 0.03 m/s for both
  mean_wg_err_mps: {vt: 0.03, ekf: 0.03}
case3:                    # Table 3 / text: mean error per component (issue bars)
  mean_err_mps: {vt: 0.04, ekf: 0.06}
case4:                    # paper text on Fig. 7: errors below 6 % (VT) and 5 % (KF) of the peak
  max_err_pct_of_peak: {vt: 6.0, ekf: 5.0}
timing:                   # paper: VT about 2-3 times faster than KF in every case
  ekf_over_vt: [2.0, 3.0]
