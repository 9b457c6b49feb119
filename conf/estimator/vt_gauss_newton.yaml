# The default VT (leaky co-state, Gauss-Newton metric), named for the form comparison.
defaults:
  - vt
  - _self_
metric: gauss_newton
