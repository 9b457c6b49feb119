"""Rigid-body 6-DOF equations (paper Eqs. 1) with a pluggable load model.

State x = (u, v, w, phi, theta, psi, p, q, r, x, y, z): body velocities [m/s], Euler angles [rad],
body rates [rad/s], NED position [m].  Controls (dA, dB, dC, dP) [rad].  Wind (ug, vg, wg) in NED
axes [m/s]; it enters through the air-relative velocity v_rel = v - R_bi w.

The same code serves the analytic "truth" loads and the network loads of the estimators; it runs
on floats (fast single flight) and on torch tensors of any batch shape (autograd, batches).
"""

from __future__ import annotations

from typing import Protocol

from ..constants import G
from ..mathops import ops, pack, unpack
from .aero import flow
from .params import VehicleParams
from .rotor import coaxial_loads
from .shroud import shroud_loads

STATE_NAMES = ("u", "v", "w", "phi", "theta", "psi", "p", "q", "r", "x", "y", "z")
CONTROL_NAMES = ("dA", "dB", "dC", "dP")


def attitude_trig(phi, theta, psi):
    """(cos phi, sin phi, cos theta, sin theta, cos psi, sin psi), computed once per call."""
    o = ops(phi, theta, psi)
    return o.cos(phi), o.sin(phi), o.cos(theta), o.sin(theta), o.cos(psi), o.sin(psi)


def rotation_body_to_ned(trig):
    """Entries of R_ib (body -> NED), row-major, from the Euler-angle trig (3-2-1 sequence)."""
    cf, sf, ct, st, cp, sp = trig
    return (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )


def wind_in_body(R, ug, vg, wg):
    """R_bi w = R_ib^T w: the wind's body-axis components."""
    return (
        R[0][0] * ug + R[1][0] * vg + R[2][0] * wg,
        R[0][1] * ug + R[1][1] * vg + R[2][1] * wg,
        R[0][2] * ug + R[1][2] * vg + R[2][2] * wg,
    )


class LoadModel(Protocol):
    """Aerodynamic + rotor loads in body axes from air-relative velocity, rates and controls."""

    def __call__(self, ur, vr, wr, p, q, r, dA, dB, dC, dP) -> tuple[tuple, dict]: ...

    # Optional: a load model with `force_only = True` also takes `moments=False`, and may then
    # return wrong moments (the accelerometer model reads only X, Y, Z) for less work.


class AnalyticLoads:
    """The truth model: blade-element coaxial rotor + shroud stand-in, full rate/control terms."""

    def __init__(self, params: VehicleParams):
        self.params = params

    def __call__(self, ur, vr, wr, p, q, r, dA, dB, dC, dP):
        P = self.params
        rot, v_R, power = coaxial_loads(ur, vr, wr, p, q, r, dA, dB, dC, dP, P.rotor, P.rho)
        f = flow(ur, vr, wr)
        shr, k, vf = shroud_loads(f, wr, p, q, r, v_R, P)
        loads = tuple(a + b for a, b in zip(rot, shr, strict=True))
        aux = {
            "v_R": v_R,
            "k": k,
            "alpha": f.alpha,
            "V": f.V,
            "Vf": vf,
            "power": power,
            "gamma": f.V / P.rotor.tip_speed,
        }
        return loads, aux


class VehicleModel:
    """x_dot = f(x, u, w) and the accelerometer output g(x, u, w) for one load model."""

    def __init__(self, params: VehicleParams, loads: LoadModel):
        self.params = params
        self.loads = loads

    def _loads(self, x, u, w, moments: bool = True):
        """Body loads at the air-relative velocity, and the pieces the 6-DOF equations reuse."""
        uu, vv, ww, phi, th, psi, p, q, r, *_ = unpack(x)
        dA, dB, dC, dP = unpack(u)
        trig = attitude_trig(phi, th, psi)
        R = rotation_body_to_ned(trig)
        wb = wind_in_body(R, *unpack(w))
        kw = {} if moments or not getattr(self.loads, "force_only", False) else {"moments": False}
        loads, aux = self.loads(uu - wb[0], vv - wb[1], ww - wb[2], p, q, r, dA, dB, dC, dP, **kw)
        return loads, aux, (uu, vv, ww, p, q, r, trig, R)

    def evaluate(self, x, u, w):
        """(x_dot, specific force (ax, ay, az) [m/s^2], aux) for state, controls, NED wind."""
        P = self.params
        (X, Y, Z, L, M, N), aux, (uu, vv, ww, p, q, r, trig, R) = self._loads(x, u, w)
        m = P.mass
        ax, ay, az = X / m, Y / m, Z / m
        xdot = rigid_body_rhs(uu, vv, ww, p, q, r, trig, R, (ax, ay, az), (L, M, N), P)
        return pack(xdot, x), pack((ax, ay, az), x), aux

    def rhs(self, x, u, w):
        return self.evaluate(x, u, w)[0]

    def specific_force(self, x, u, w):
        """The accelerometer model g alone: the loads without their moments (a network load
        model then skips its moment networks: 4 of its 12 are evaluated, not 8)."""
        (X, Y, Z, *_), _, _ = self._loads(x, u, w, moments=False)
        m = self.params.mass
        return pack((X / m, Y / m, Z / m), x)


def rigid_body_rhs(u, v, w, p, q, r, trig, R, accel, moment, P: VehicleParams):
    """Eqs. (1) with I_xz = 0; accel is the specific force (loads / mass), moment (L, M, N)."""
    Ix, Iy, Iz = P.inertia
    cf, sf, ct, st = trig[:4]
    ax, ay, az = accel
    L, M, N = moment
    tt = st / ct
    return (
        ax - G * st - q * w + r * v,
        ay + G * ct * sf - r * u + p * w,
        az + G * ct * cf - p * v + q * u,
        p + (sf * q + cf * r) * tt,
        cf * q - sf * r,
        (sf * q + cf * r) / ct,
        ((Iy - Iz) * q * r + L) / Ix,
        ((Iz - Ix) * p * r + M) / Iy,
        ((Ix - Iy) * p * q + N) / Iz,
        R[0][0] * u + R[0][1] * v + R[0][2] * w,
        R[1][0] * u + R[1][1] * v + R[1][2] * w,
        R[2][0] * u + R[2][1] * v + R[2][2] * w,
    )
