"""Coaxial rigid-rotor blade-element model (MODELING.md section 3).

Closed-form integrals of steady blade-element theory with uniform inflow, no tip loss, root
cut-out x0.  Every function works on floats and on torch tensors (see `mathops`).  Coefficients
are normalised by rho pi R^2 (Omega R)^2, moments also by R.

Signs: upper rotor s = +1 (counter-clockwise seen from above), lower s = -1.  CT thrust up,
CH rearward, CY rightward, CL roll (right side down), CM pitch (nose up), CQ torque opposing
the rotor's rotation, so the reaction yaws the airframe by +s*Q.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import torch

from ..mathops import ops
from .params import RotorParams


@dataclass(frozen=True)
class BladeConstants:
    """Span integrals B_n = (1 - x0^n)/n and the lumped factors A = a sigma / 2, sigma delta."""

    B1: float
    B2: float
    B3: float
    B4: float
    A: float
    sd: float

    @classmethod
    @functools.cache
    def of(cls, rp: RotorParams) -> BladeConstants:
        b = [(1 - rp.x0**n) / n for n in (1, 2, 3, 4)]
        return cls(*b, A=rp.lift_slope * rp.solidity / 2, sd=rp.solidity * rp.profile_drag)


def thrust_at_zero_inflow(mux, muy, pb, qb, th0, thtw, th1c, th1s, s, k: BladeConstants):
    """c0 in CT = c0 - A B2 lambda: the part of the thrust that does not depend on inflow."""
    mu2 = mux * mux + muy * muy
    return k.A * (
        th0 * (k.B3 + mu2 * k.B1 / 2)
        + thtw * (k.B4 + mu2 * k.B2 / 2)
        + k.B2 * (mux * th1s + s * muy * th1c)
        + (k.B2 / 2) * s * (mux * pb + muy * qb)
    )


def blade_coefficients(mux, muy, lam, pb, qb, th0, thtw, th1c, th1s, s, k: BladeConstants):
    """(CT, CH, CY, CL, CM, CQ) of one rotor; lam = lambda_i - mu_z (positive down through disc)."""
    B1, B2, B3, B4, A, sd = k.B1, k.B2, k.B3, k.B4, k.A, k.sd
    mux2, muy2 = mux * mux, muy * muy
    mu2 = mux2 + muy2
    tw = th0 * B3 + thtw * B4  # pitch-weighted span integral that recurs below
    CT = thrust_at_zero_inflow(mux, muy, pb, qb, th0, thtw, th1c, th1s, s, k) - A * B2 * lam
    CL = -A * (
        s * (th1s * (B4 / 2 + (3 * mux2 + muy2) * B2 / 8) + mux * tw - mux * lam * B2 / 2)
        + th1c * mux * muy * B2 / 4
        + pb * B4 / 2
    )
    CM = -A * (
        th1c * (B4 / 2 + (mux2 + 3 * muy2) * B2 / 8)
        + s * mux * muy * th1s * B2 / 4
        + s * muy * (tw - lam * B2 / 2)
        + qb * B4 / 2
    )
    CH = (sd / 2) * mux * B2 + A * (
        th0 * (mux * lam * B1 / 2 - s * pb * B3 / 2)
        + thtw * (mux * lam * B2 / 2 - s * pb * B4 / 2)
        + th1s * (lam * B2 / 2 - (B2 / 8) * s * (3 * mux * pb + muy * qb))
        - th1c * (B2 / 8) * (mux * qb + muy * pb)
        + s * pb * lam * B2
    )
    CY = -(sd / 2) * muy * B2 + A * (
        th0 * (s * qb * B3 / 2 - muy * lam * B1 / 2)
        + thtw * (s * qb * B4 / 2 - muy * lam * B2 / 2)
        + th1c * ((B2 / 8) * (mux * pb + 3 * muy * qb) - s * lam * B2 / 2)
        + s * th1s * (B2 / 8) * (mux * qb + muy * pb)
        - s * qb * lam * B2
    )
    CQ = (sd / 2) * (B4 + mu2 * B2 / 2) + A * (
        tw * (lam - s * (mux * pb + muy * qb) / 2)
        + th1s * (mux * lam * B2 / 2 - s * pb * B4 / 2)
        + th1c * (s * muy * lam * B2 / 2 - qb * B4 / 2)
        - lam * lam * B2
        - (pb * pb + qb * qb) * B4 / 2
    )
    return CT, CH, CY, CL, CM, CQ


def solve_inflow(c0, c1, mu2, muz, floor: float, iterations: int):
    """Uniform inflow lambda_i of both rotors as one disc (Glauert momentum theory).

    Solves 2 lambda_i d = c0 - c1 lambda_i with d = max(sqrt(mu^2 + (lambda_i - mu_z)^2), floor),
    i.e. CT_total(lambda_i) = c0 - c1 lambda_i.  c1 = 0 when the thrust is given (network model).
    The floor clips the vortex-ring state, where momentum theory has no valid solution: in steep
    descent near the induced velocity lambda -> 0 and the momentum equation would predict an
    unbounded inflow.  With the floor the disc is treated as a "momentum sink" of fixed mass flux.

    Newton iterations run without autograd; one last differentiable step from the converged
    point gives exact first derivatives (implicit-function theorem) at a fraction of the cost.
    """
    o = ops(c0, mu2, muz)

    def residual(li):
        lam = li - muz
        d_raw = o.sqrt(mu2 + lam * lam)
        d = o.clamp_min(d_raw, floor)
        return 2 * li * d + c1 * li - c0, d, d_raw, lam

    def step(li):
        F, d, d_raw, lam = residual(li)
        active = (d_raw > floor) if o.is_tensor else float(d_raw > floor)
        return li - F / (2 * d + 2 * li * lam / d * active + c1)

    # F(0) = -c0 and F(h) has the sign of c0 at h = c0 / (2 floor + c1), so [0, h] (or [h, 0])
    # brackets a root: the fallback when Newton cycles across the floor's kink in steep descent.
    if o.is_tensor:
        with torch.no_grad():
            c0d = c0.detach()
            muzd = muz.detach() if isinstance(muz, torch.Tensor) else muz
            li = torch.sqrt(torch.abs(c0d) / 2 + 1e-6) * torch.sign(c0d + 1e-12)
            li = li + torch.clamp(torch.as_tensor(muzd, dtype=c0d.dtype), min=0)
            for _ in range(iterations):
                li = step(li)
            bad = residual(li)[0].abs() > _INFLOW_TOL * (1 + c0d.abs())
            if bool(bad.any()):
                li = torch.where(bad, _bisect(residual, c0d / (2 * floor + c1), torch), li)
        return step(li)
    li = (abs(c0) / 2 + 1e-6) ** 0.5 * (1.0 if c0 >= 0 else -1.0) + max(muz, 0.0)
    for _ in range(iterations + 1):
        new = step(li)
        if abs(new - li) <= 1e-15:  # converged to round-off: more steps change nothing
            return new
        li = new
    if abs(residual(li)[0]) > _INFLOW_TOL * (1 + abs(c0)):
        li = step(_bisect(residual, c0 / (2 * floor + c1), None))
    return li


_INFLOW_TOL = 1e-13


def _bisect(residual, h, xp, iterations: int = 80):
    """Root of residual on the bracket between 0 and h (floats or tensors); 80 halvings reach
    round-off for |h| < 10."""
    if xp is None:
        lo, hi = min(0.0, h), max(0.0, h)
    else:
        lo, hi = xp.minimum(h, xp.zeros_like(h)), xp.maximum(h, xp.zeros_like(h))
    for _ in range(iterations):
        mid = (lo + hi) / 2
        neg = residual(mid)[0] < 0
        if xp is None:
            lo, hi = (mid, hi) if neg else (lo, mid)
        else:
            lo, hi = xp.where(neg, mid, lo), xp.where(neg, hi, mid)
    return (lo + hi) / 2


def rotor_pitch(dA, dB, dC, dP, twist):
    """Control mixing -> blade pitch of (upper, lower): (theta0, theta_tw, theta1c, theta1s, s)."""
    upper = (dC + dP, twist, -dB, -dA, 1.0)
    lower = (dC - dP, twist, -dB, dA, -1.0)
    return upper, lower


def coaxial_loads(ur, vr, wr, p, q, r, dA, dB, dC, dP, rp: RotorParams, rho: float):
    """Body-axis force (X, Y, Z) [N] and moment (L, M, N) [N m] of both rotors, with the hub
    offsets, plus the induced velocity v_R = lambda_i Omega R [m/s] and the shaft power [W]."""
    k = rp.blade_constants
    vt = rp.tip_speed
    mux, muy, muz = ur / vt, vr / vt, wr / vt
    pb, qb = p / rp.omega, q / rp.omega
    mu2 = mux * mux + muy * muy
    blades = rotor_pitch(dA, dB, dC, dP, rp.twist)
    c0 = sum(thrust_at_zero_inflow(mux, muy, pb, qb, *b, k) for b in blades)
    # CT_total = c0 - 2 A B2 (lambda_i - mu_z): move the mu_z part into c0.
    li = solve_inflow(
        c0 + 2 * k.A * k.B2 * muz, 2 * k.A * k.B2, mu2, muz, rp.vrs_min_inflow, rp.newton_iterations
    )
    lam = li - muz
    fscale = rho * rp.disc_area * vt * vt
    mscale = fscale * rp.radius
    X = Y = Z = L = M = N = Q = 0.0
    for b, hub_z in zip(blades, (rp.hub_z_upper, rp.hub_z_lower), strict=True):
        CT, CH, CY, CL, CM, CQ = blade_coefficients(mux, muy, lam, pb, qb, *b, k)
        s = b[4]
        fx, fy, fz = -CH * fscale, CY * fscale, -CT * fscale
        X, Y, Z = X + fx, Y + fy, Z + fz
        # hub offset r = (0, 0, hub_z): r x F = (-hub_z fy, hub_z fx, 0)
        L = L + CL * mscale - hub_z * fy
        M = M + CM * mscale + hub_z * fx
        N = N + s * CQ * mscale
        Q = Q + CQ
    return (X, Y, Z, L, M, N), li * vt, Q * mscale * rp.omega
