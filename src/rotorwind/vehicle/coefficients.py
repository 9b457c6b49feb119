"""Dimensionless coefficients of the analytic models as the networks see them (MODELING.md s.5).

Shroud: six wind-frame coefficients C_x..C_n(alpha, k) at zero rates.
Rotor:  six wind-frame coefficients C_xT..C_nT(alpha, gamma) at zero rates and the reference
controls, in the paper's Eq. (5) convention: (X_T, Y_T, Z_T) = -rho pi R^2 (Omega R)^2 (CxT, CyT,
CzT) and (L_T, M_T, N_T) = rho pi R^2 (Omega R)^2 R (ClT, CmT, CnT), both rotors and hub offsets.

gamma = V / (Omega R) is the advance ratio.  A negative gamma means the same flow with the
velocity reversed: (u_r, w_r) = gamma Omega R (cos alpha, sin alpha), i.e. flight backwards and
with the opposite vertical component.  The run-time model always uses gamma >= 0 with the
sideslip rotation beta_h, so the gamma < 0 half of the paper's box only adds training data.
"""

from __future__ import annotations

import torch

from .params import VehicleParams
from .rotor import coaxial_loads
from .shroud import SHROUD_NAMES, wind_coefficients

ROTOR_NAMES = ("CxT", "CyT", "CzT", "ClT", "CmT", "CnT")
ROTOR_RATE_INPUTS = ("p/Omega", "q/Omega", "r/Omega")
SHROUD_RATE_INPUTS = ("pD/2Vf", "qD/2Vf", "rD/2Vf")


def rotor_scales(P: VehicleParams) -> tuple[float, float]:
    """(force scale rho pi R^2 (Omega R)^2 [N], moment scale = force scale * R [N m])."""
    r = P.rotor
    f = P.rho * r.disc_area * r.tip_speed**2
    return f, f * r.radius


def rotor_coefficients(alpha, gamma, controls, P: VehicleParams, rates=(0.0, 0.0, 0.0)):
    """Six rotor coefficients (Eq. 5 convention) in the wind frame, inflow solved.

    alpha, gamma: tensors of one shape; controls (dA, dB, dC, dP) [rad]; rates (p, q, r) [rad/s].
    """
    V = gamma * P.rotor.tip_speed
    ur, wr = V * torch.cos(alpha), V * torch.sin(alpha)
    (X, Y, Z, L, M, N), _, _ = coaxial_loads(ur, 0.0 * ur, wr, *rates, *controls, P.rotor, P.rho)
    fs, ms = rotor_scales(P)
    return torch.stack([-X / fs, -Y / fs, -Z / fs, L / ms, M / ms, N / ms], -1)


def shroud_coefficients(alpha, k, P: VehicleParams):
    """Six shroud coefficients in the wind frame at zero rates, shape (..., 6)."""
    return torch.stack(torch.broadcast_tensors(*wind_coefficients(alpha, k, P)), -1)


def rotor_derivatives(alpha0: float, gamma0: float, controls0, P: VehicleParams, h: float = 1e-5):
    """Constant rotary (per p/Omega, q/Omega, r/Omega) and control (per rad) derivatives of the
    six rotor coefficients at (alpha0, gamma0, controls0), by centred differences (MODELING s.5).

    Returns (rate (6, 3), control (6, 4)) numpy arrays.
    """
    a = torch.tensor(alpha0, dtype=torch.float64)
    g = torch.tensor(gamma0, dtype=torch.float64)
    c0 = [float(c) for c in controls0]
    om = P.rotor.omega

    def coeffs(controls, rates):
        return rotor_coefficients(
            a,
            g,
            [torch.tensor(c, dtype=torch.float64) for c in controls],
            P,
            [torch.tensor(r, dtype=torch.float64) for r in rates],
        )

    zero = [0.0, 0.0, 0.0]
    rate_cols, ctrl_cols = [], []
    for j in range(3):
        hi, lo = list(zero), list(zero)
        hi[j], lo[j] = h * om, -h * om
        rate_cols.append((coeffs(c0, hi) - coeffs(c0, lo)) / (2 * h))
    for j in range(4):
        hi, lo = list(c0), list(c0)
        hi[j] += h
        lo[j] -= h
        ctrl_cols.append((coeffs(hi, zero) - coeffs(lo, zero)) / (2 * h))
    return torch.stack(rate_cols, -1).numpy(), torch.stack(ctrl_cols, -1).numpy()


def shroud_rate_derivatives(P: VehicleParams):
    """Body-axis rotary derivatives of (Cx..Cn) per normalised rate (p, q, r) D/(2 V_f), (6, 3).

    The stand-in's rate terms are constant in (alpha, k); kept as a matrix so a model with
    (alpha, k)-dependent terms can replace it without changing the network vehicle model.
    """
    import numpy as np

    d = np.zeros((6, 3))
    d[3, 0], d[4, 1], d[5, 2] = P.shroud.Cl_p, P.shroud.Cm_q, P.shroud.Cn_r
    return d


__all__ = [
    "ROTOR_NAMES",
    "SHROUD_NAMES",
    "rotor_coefficients",
    "shroud_coefficients",
    "rotor_derivatives",
    "shroud_rate_derivatives",
    "rotor_scales",
]
