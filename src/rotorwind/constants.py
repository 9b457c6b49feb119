"""Physical constants: the one place they are written down."""

G = 9.81  # m/s^2, standard gravity (MODELING.md section 1)
DEG = 0.017453292519943295  # rad per degree
