"""Flow angles and the wind-frame <-> body-frame rotation shared by the analytic and network models.

The "in-plane wind frame" is the body frame turned about z by the horizontal sideslip
beta_h = atan2(v_r, u_r); the vehicle is axisymmetric about z, so its coefficients depend on
alpha = atan2(w_r, sqrt(u_r^2 + v_r^2)) and k (or gamma) only, and are rotated by beta_h.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..mathops import ops

# Keeps sqrt differentiable at zero horizontal airspeed (hover): 1e-6 m/s changes no result.
_EPS = 1e-6


@dataclass
class Flow:
    """Air-relative flow at the vehicle (floats or tensors of one batch shape)."""

    V: object  # airspeed |v_rel| [m/s]
    alpha: object  # angle of attack [rad]
    cos_b: object  # cos beta_h
    sin_b: object  # sin beta_h


def flow(ur, vr, wr) -> Flow:
    o = ops(ur, vr, wr)
    vh = o.sqrt(ur * ur + vr * vr + _EPS * _EPS)
    V = o.sqrt(vh * vh + wr * wr)
    return Flow(V=V, alpha=o.atan2(wr, vh), cos_b=ur / vh, sin_b=vr / vh)


def velocity_parameter(V, wr, v_R):
    """k = V / |v_R - V sin(alpha)| (paper's velocity parameter) and V_f of Eq. (4)."""
    o = ops(V, wr, v_R)
    through = o.clamp_min(o.abs(v_R - wr), 1e-3)  # floor: k stays finite if v_R == w_r
    vf = o.sqrt(V * V - wr * wr + through * through)
    return V / through, vf


def to_body(fx_w, fy_w, fz_w, l_w, m_w, n_w, f: Flow):
    """Rotate wind-frame forces and moments (or their coefficients) to body axes by beta_h."""
    c, s = f.cos_b, f.sin_b
    return (
        fx_w * c - fy_w * s,
        fx_w * s + fy_w * c,
        fz_w,
        l_w * c - m_w * s,
        l_w * s + m_w * c,
        n_w,
    )
