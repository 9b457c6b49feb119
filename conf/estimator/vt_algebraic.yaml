# The paper's VT: the algebraic co-state with the plain gradient metric (form comparison, docs/estimators.md).
defaults:
  - vt
  - _self_
costate: algebraic
metric: gradient
