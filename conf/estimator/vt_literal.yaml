# The paper's VT: the literal co-state with the plain gradient metric (form comparison, docs/estimators.md).
defaults:
  - vt
  - _self_
costate: literal
metric: gradient
