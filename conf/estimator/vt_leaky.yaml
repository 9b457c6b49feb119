# The paper's VT: the leaky co-state with the plain gradient metric (form comparison, docs/estimators.md).
defaults:
  - vt
  - _self_
costate: leaky
metric: gradient
leak_time_s: 0.1
