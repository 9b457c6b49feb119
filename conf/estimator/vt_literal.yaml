# The VT with the literal co-state (for the form comparison of docs/vt_forms.md).
defaults:
  - vt
  - _self_
costate: literal
