"""The analytic vehicle's x_dot = f(x, u, w) flattened into one function with its constants
hoisted: the simulator's right-hand side (issue 14).

`VehicleModel(P, AnalyticLoads(P)).evaluate` is the reference (one physics source for floats,
tensors and autograd, written as small functions); this is the same arithmetic for the two
back-ends that only integrate: Python floats (the single-flight simulator, ~40,000 calls a
flight) and float64 numpy arrays of B flights (the batched simulator).  Every parameter
product is computed once here, the two rotors share their common terms, and nothing is
allocated but the result tuples.  Agreement with the reference is tested to round-off
(tests/test_kernel.py).
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import G
from .aero import _EPS
from .params import VehicleParams
from .rotor import _INFLOW_TOL

AUX_NAMES = ("v_R", "k", "gamma", "alpha", "V", "power")  # the simulator's logged aux order


class _Floats:
    """Python-float primitives of the kernel."""

    sqrt, sin, cos, atan2 = math.sqrt, math.sin, math.cos, math.atan2
    maximum = staticmethod(max)

    @staticmethod
    def sign_pos(x):  # 1 for x >= 0, else -1
        return 1.0 if x >= 0 else -1.0

    @staticmethod
    def where(c, a, b):
        return a if c else b


class _Arrays:
    """numpy primitives of the kernel (elementwise over flights)."""

    sqrt, sin, cos, atan2, maximum = np.sqrt, np.sin, np.cos, np.arctan2, np.maximum

    @staticmethod
    def sign_pos(x):
        return np.where(x >= 0, 1.0, -1.0)

    where = staticmethod(np.where)


class AnalyticRHS:
    """x_dot, specific force and aux of the analytic vehicle, on floats or (B,) arrays."""

    def __init__(self, params: VehicleParams, arrays: bool = False):
        self.params, self.arrays = params, arrays
        self.xp = _Arrays if arrays else _Floats
        P, rp = params, params.rotor
        k, sp = rp.blade_constants, P.shroud
        vt = rp.tip_speed
        self.vt, self.omega = vt, rp.omega
        self.floor, self.iterations = rp.vrs_min_inflow, rp.newton_iterations
        self.twist, self.hub = rp.twist, (rp.hub_z_upper, rp.hub_z_lower)
        self.B1, self.B2, self.B3, self.B4, self.A = k.B1, k.B2, k.B3, k.B4, k.A
        self.sd2 = k.sd / 2
        self.fscale = P.rho * rp.disc_area * vt * vt
        self.mscale = self.fscale * rp.radius
        S, D = P.area, P.diameter
        self.ram = -2 * sp.k_chi * (rp.disc_area / S)
        self.fx_S, self.fz_S, self.hm_D, self.K_M = sp.f_x / S, sp.f_z / S, sp.h_m / D, sp.K_M
        self.rate = (sp.Cl_p * D / 2, sp.Cm_q * D / 2, sp.Cn_r * D / 2)
        self.qS, self.D = 0.5 * P.rho * S, D
        self.m, self.inertia = P.mass, P.inertia

    # ------------------------------------------------------------------ inflow

    def _inflow(self, c0, c1, mu2, muz):
        """solve_inflow (rotor.py) on floats: Newton from the same start, stopped at
        round-off, the bisection fallback where Newton did not converge."""
        floor = self.floor

        def residual(li):
            lam = li - muz
            d = max(math.sqrt(mu2 + lam * lam), floor)
            return 2 * li * d + c1 * li - c0

        def step(li):
            lam = li - muz
            d_raw = math.sqrt(mu2 + lam * lam)
            d = d_raw if d_raw > floor else floor
            F = 2 * li * d + c1 * li - c0
            slope = 2 * d + (2 * li * lam / d if d_raw > floor else 0.0) + c1
            return li - F / slope

        li = (abs(c0) / 2 + 1e-6) ** 0.5 * (1.0 if c0 >= 0 else -1.0) + max(muz, 0.0)
        for _ in range(self.iterations + 1):
            new = step(li)
            if abs(new - li) <= 1e-15:
                return new
            li = new
        if abs(residual(li)) > _INFLOW_TOL * (1 + abs(c0)):
            h = c0 / (2 * floor + c1)
            lo, hi = min(0.0, h), max(0.0, h)
            for _ in range(80):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if residual(mid) < 0 else (lo, mid)
            li = step((lo + hi) / 2)
        return li

    def _inflow_arrays(self, c0, c1, mu2, muz):
        """The same on (B,) arrays: a fixed number of Newton steps (iterations + 1; converged
        flights stay at their root), then the bisection where the residual is still large."""
        floor = self.floor

        def residual(li):
            lam = li - muz
            return 2 * li * np.maximum(np.sqrt(mu2 + lam * lam), floor) + c1 * li - c0

        def step(li):
            lam = li - muz
            d_raw = np.sqrt(mu2 + lam * lam)
            active = d_raw > floor
            d = np.where(active, d_raw, floor)
            F = 2 * li * d + c1 * li - c0
            return li - F / (2 * d + np.where(active, 2 * li * lam / d, 0.0) + c1)

        li = np.sqrt(np.abs(c0) / 2 + 1e-6) * np.where(c0 >= 0, 1.0, -1.0) + np.maximum(muz, 0.0)
        for _ in range(self.iterations + 1):
            li = step(li)
        bad = np.abs(residual(li)) > _INFLOW_TOL * (1 + np.abs(c0))
        if bad.any():
            h = c0 / (2 * floor + c1)
            lo, hi = np.minimum(h, 0.0), np.maximum(h, 0.0)
            for _ in range(80):
                mid = (lo + hi) / 2
                neg = residual(mid) < 0
                lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
            li = np.where(bad, step((lo + hi) / 2), li)
        return li

    # ------------------------------------------------------------------ loads

    def _blade(self, c, th0, th1c, th1s, s):
        """(CT, CH, CY, CL, CM, CQ) of one rotor (blade_coefficients, rotor.py) from the
        rotors' common terms c."""
        B1, B2, B3, B4, A = self.B1, self.B2, self.B3, self.B4, self.A
        mux, muy, lam, pb, qb, mux2, muy2, mu2, thtw, sd2, a1 = c
        tw = th0 * B3 + thtw * B4
        mxmy = mux * muy
        CT = (
            A
            * (
                th0 * (B3 + mu2 * B1 / 2)
                + a1
                + B2 * (mux * th1s + s * muy * th1c)
                + (B2 / 2) * s * (mux * pb + muy * qb)
            )
            - A * B2 * lam
        )
        CL = -A * (
            s * (th1s * (B4 / 2 + (3 * mux2 + muy2) * B2 / 8) + mux * tw - mux * lam * B2 / 2)
            + th1c * mxmy * B2 / 4
            + pb * B4 / 2
        )
        CM = -A * (
            th1c * (B4 / 2 + (mux2 + 3 * muy2) * B2 / 8)
            + s * mxmy * th1s * B2 / 4
            + s * muy * (tw - lam * B2 / 2)
            + qb * B4 / 2
        )
        CH = sd2 * mux * B2 + A * (
            th0 * (mux * lam * B1 / 2 - s * pb * B3 / 2)
            + thtw * (mux * lam * B2 / 2 - s * pb * B4 / 2)
            + th1s * (lam * B2 / 2 - (B2 / 8) * s * (3 * mux * pb + muy * qb))
            - th1c * (B2 / 8) * (mux * qb + muy * pb)
            + s * pb * lam * B2
        )
        CY = -sd2 * muy * B2 + A * (
            th0 * (s * qb * B3 / 2 - muy * lam * B1 / 2)
            + thtw * (s * qb * B4 / 2 - muy * lam * B2 / 2)
            + th1c * ((B2 / 8) * (mux * pb + 3 * muy * qb) - s * lam * B2 / 2)
            + s * th1s * (B2 / 8) * (mux * qb + muy * pb)
            - s * qb * lam * B2
        )
        CQ = sd2 * (B4 + mu2 * B2 / 2) + A * (
            tw * (lam - s * (mux * pb + muy * qb) / 2)
            + th1s * (mux * lam * B2 / 2 - s * pb * B4 / 2)
            + th1c * (s * muy * lam * B2 / 2 - qb * B4 / 2)
            - lam * lam * B2
            - (pb * pb + qb * qb) * B4 / 2
        )
        return CT, CH, CY, CL, CM, CQ

    def _c0(self, mux, muy, pb, qb, mu2, th0, thtw, th1c, th1s, s):
        """thrust_at_zero_inflow (rotor.py)."""
        B1, B2, B3, B4 = self.B1, self.B2, self.B3, self.B4
        return self.A * (
            th0 * (B3 + mu2 * B1 / 2)
            + thtw * (B4 + mu2 * B2 / 2)
            + B2 * (mux * th1s + s * muy * th1c)
            + (B2 / 2) * s * (mux * pb + muy * qb)
        )

    def _rotors(self, ur, vr, wr, p, q, dA, dB, dC, dP):
        """coaxial_loads (rotor.py): (X, Y, Z, L, M, N), v_R [m/s], power [W]."""
        vt, tw = self.vt, self.twist
        mux, muy, muz = ur / vt, vr / vt, wr / vt
        pb, qb = p / self.omega, q / self.omega
        mux2, muy2 = mux * mux, muy * muy
        mu2 = mux2 + muy2
        up, lo = (dC + dP, -dB, -dA, 1.0), (dC - dP, -dB, dA, -1.0)
        c0 = self._c0(mux, muy, pb, qb, mu2, up[0], tw, *up[1:]) + self._c0(
            mux, muy, pb, qb, mu2, lo[0], tw, *lo[1:]
        )
        c1 = 2 * self.A * self.B2
        solve = self._inflow_arrays if self.arrays else self._inflow
        li = solve(c0 + c1 * muz, c1, mu2, muz)
        lam = li - muz
        common = (
            mux,
            muy,
            lam,
            pb,
            qb,
            mux2,
            muy2,
            mu2,
            tw,
            self.sd2,
            tw * (self.B4 + mu2 * self.B2 / 2),
        )
        fs, ms = self.fscale, self.mscale
        (Tu, Hu, Yu, Lu, Mu, Qu), (Tl, Hl, Yl, Ll, Ml, Ql) = (
            self._blade(common, *up),
            self._blade(common, *lo),
        )
        hu, hl = self.hub
        fxu, fxl, fyu, fyl = -Hu * fs, -Hl * fs, Yu * fs, Yl * fs
        return (
            (
                fxu + fxl,
                fyu + fyl,
                -Tu * fs - Tl * fs,
                (Lu * ms - hu * fyu) + (Ll * ms - hl * fyl),
                (Mu * ms + hu * fxu) + (Ml * ms + hl * fxl),
                Qu * ms - Ql * ms,
            ),
            li * vt,
            (Qu + Ql) * ms * self.omega,
        )

    def evaluate(self, x, u, w):
        """(x_dot (12), specific force (3) [m/s^2], aux (AUX_NAMES)) for state x (12), controls
        u (4) [rad], NED wind w (3) [m/s], as sequences of floats or of (B,) arrays."""
        xp = self.xp
        uu, vv, ww, phi, th, psi, p, q, r = x[:9]
        cf, sf, ct, st, cp, sp = (
            xp.cos(phi),
            xp.sin(phi),
            xp.cos(th),
            xp.sin(th),
            xp.cos(psi),
            xp.sin(psi),
        )
        R00, R01, R02 = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
        R10, R11, R12 = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
        R20, R21, R22 = -st, sf * ct, cf * ct
        ug, vg, wg = w
        ur = uu - (R00 * ug + R10 * vg + R20 * wg)
        vr = vv - (R01 * ug + R11 * vg + R21 * wg)
        wr = ww - (R02 * ug + R12 * vg + R22 * wg)
        (X, Y, Z, L, M, N), v_R, power = self._rotors(ur, vr, wr, p, q, *u)
        # flow (aero.py) and the shroud (shroud.py)
        vh = xp.sqrt(ur * ur + vr * vr + _EPS * _EPS)
        V = xp.sqrt(vh * vh + wr * wr)
        alpha = xp.atan2(wr, vh)
        cb, sb = ur / vh, vr / vh
        through = xp.maximum(abs(v_R - wr), 1e-3)
        vf = xp.sqrt(V * V - wr * wr + through * through)
        k = V / through
        ca, sa = xp.cos(alpha), xp.sin(alpha)
        kk = k * k
        e = 1.0 / (1.0 + kk * ca * ca)
        ke = kk * e
        cx_m = self.ram * k * ca * e
        cx = cx_m - self.fx_S * ke * ca
        cz = -self.fz_S * ke * sa
        cm = -cx_m * self.hm_D + self.K_M * ke * sa * ca
        qs = self.qS * vf * vf
        qsd = qs * self.D
        rs = 1.0 / vf
        rl, rm, rn = self.rate
        m = self.m
        ax = (X + cx * cb * qs) / m
        ay = (Y + cx * sb * qs) / m
        az = (Z + cz * qs) / m
        L = L + (rl * p * rs - cm * sb) * qsd
        M = M + (cm * cb + rm * q * rs) * qsd
        N = N + rn * r * rs * qsd
        Ix, Iy, Iz = self.inertia
        tt = st / ct
        sq_cr = sf * q + cf * r
        xdot = (
            ax - G * st - q * ww + r * vv,
            ay + G * ct * sf - r * uu + p * ww,
            az + G * ct * cf - p * vv + q * uu,
            p + sq_cr * tt,
            cf * q - sf * r,
            sq_cr / ct,
            ((Iy - Iz) * q * r + L) / Ix,
            ((Iz - Ix) * p * r + M) / Iy,
            ((Ix - Iy) * p * q + N) / Iz,
            R00 * uu + R01 * vv + R02 * ww,
            R10 * uu + R11 * vv + R12 * ww,
            R20 * uu + R21 * vv + R22 * ww,
        )
        return xdot, (ax, ay, az), (v_R, k, V / self.vt, alpha, V, power)
