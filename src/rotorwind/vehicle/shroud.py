"""Shroud/fuselage aerodynamics: a physics-based stand-in for the paper's Ref. 2 (MODELING.md s.4).

Coefficients depend on alpha and k plus linear rate terms, not on sideslip; forces are normalised
by 1/2 rho V_f^2 S and moments by 1/2 rho V_f^2 S D (Eqs. 3-4).  Rates are normalised by
D/(2 V_f), not the paper's D/(2 V), which keeps hover finite (V_f >= v_R > 0).
"""

from __future__ import annotations

from ..mathops import ops
from .aero import Flow, to_body, velocity_parameter
from .params import VehicleParams

SHROUD_NAMES = ("Cx", "Cy", "Cz", "Cl", "Cm", "Cn")


def wind_coefficients(alpha, k, P: VehicleParams):
    """Six wind-frame coefficients at zero rates (Cy, Cl, Cn vanish by axial symmetry)."""
    o = ops(alpha, k)
    sp, S = P.shroud, P.area
    ca, sa = o.cos(alpha), o.sin(alpha)
    e = 1.0 / (1.0 + k * k * ca * ca)
    ke = k * k * e
    cx_m = -2 * sp.k_chi * (P.rotor.disc_area / S) * k * ca * e  # ram drag of the turned flow
    cx = cx_m - (sp.f_x / S) * ke * ca  # + edgewise parasite drag
    cz = -(sp.f_z / S) * ke * sa  # axial parasite drag
    cm = -cx_m * (sp.h_m / P.diameter) + sp.K_M * ke * sa * ca  # ram drag at the lip + Munk
    zero = 0.0 * cx
    return cx, zero, cz, zero, cm, zero


def rate_coefficients(p_hat, q_hat, r_hat, P: VehicleParams):
    """Body-axis rate-damping moment coefficients (Cl, Cm, Cn) from normalised rates."""
    sp = P.shroud
    return sp.Cl_p * p_hat, sp.Cm_q * q_hat, sp.Cn_r * r_hat


def shroud_loads(f: Flow, wr, p, q, r, v_R, P: VehicleParams):
    """Body-axis (X, Y, Z, L, M, N) of the shroud [N, N m], plus k and V_f."""
    k, vf = velocity_parameter(f.V, wr, v_R)
    c = to_body(*wind_coefficients(f.alpha, k, P), f)
    rate_scale = P.diameter / (2 * vf)
    dl, dm, dn = rate_coefficients(p * rate_scale, q * rate_scale, r * rate_scale, P)
    qs = 0.5 * P.rho * vf * vf * P.area
    qsd = qs * P.diameter
    return (
        (c[0] * qs, c[1] * qs, c[2] * qs, (c[3] + dl) * qsd, (c[4] + dm) * qsd, (c[5] + dn) * qsd),
        k,
        vf,
    )
