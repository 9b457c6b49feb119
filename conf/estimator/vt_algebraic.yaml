# The VT with the algebraic co-state (for the form comparison of docs/vt_forms.md).
defaults:
  - vt
  - _self_
costate: algebraic
