"""The analytic vehicle's x_dot = f(x, u, w) flattened into one function with its constants
hoisted: the simulator's right-hand side (issue 14).

`VehicleModel(P, AnalyticLoads(P)).evaluate` is the reference (one physics source for floats,
tensors and autograd, written as small functions); this is the same arithmetic for the two
back-ends that only integrate: Python floats (the single-flight simulator, 4 calls per RK4
step, 20,000 for a 50 s flight at 100 Hz) and float64 numpy arrays of B flights (the batched
simulator).  Every parameter product is computed once here, the two rotors enter as their
sums and differences, and nothing is allocated but the result tuples.  Agreement with the
reference is tested to round-off (tests/test_kernel.py).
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


class _RotorConstants:
    """Products of the blade constants (BladeConstants, rotor.py) and the twist tw in the
    coaxial polynomials; names say the product (AB2_4 = A B2 / 4, AB4_tw2 = 2 A B4 tw)."""

    def __init__(self, k, tw: float):
        A, B1, B2, B3, B4, sd2 = k.A, k.B1, k.B2, k.B3, k.B4, k.sd / 2
        self.AB1, self.AB2, self.AB3, self.AB4 = A * B1, A * B2, A * B3, A * B4
        self.AB2_2, self.AB2_4, self.AB3_2 = 2 * A * B2, A * B2 / 4, 2 * A * B3
        self.AB2_tw, self.AB4_tw, self.AB4_tw2 = A * B2 * tw, A * B4 * tw, 2 * A * B4 * tw
        self.B2sd2, self.B2sd2_2, self.B4sd2_2 = B2 * sd2, 2 * B2 * sd2, 2 * B4 * sd2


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
        self.k = _RotorConstants(k, rp.twist)
        self.hub_sum = (rp.hub_z_upper + rp.hub_z_lower) / 2
        self.hub_diff = (rp.hub_z_upper - rp.hub_z_lower) / 2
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
        """The same on (B,) arrays: Newton steps until every flight's step is at round-off (at
        most iterations + 1; a converged flight stays at its root), then the bisection where
        the residual is still large."""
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
            new = step(li)
            done = np.abs(new - li).max() <= 1e-15  # every flight at round-off, as the floats stop
            li = new
            if done:
                break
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

    def _rotors(self, ur, vr, wr, p, q, dA, dB, dC, dP):
        """coaxial_loads (rotor.py): (X, Y, Z, L, M, N), v_R [m/s], power [W].

        Only sums and differences of the two rotors' blade_coefficients enter the loads, and
        with th0 = dC +- dP, th1c = -dB, th1s = -+dA, s = +-1 they are short polynomials
        (expanded with sympy, regrouped by hand): sT, sH, ... = upper + lower, dH, dY, dQ =
        upper - lower.  ~100 operations for both rotors, against ~300 for two evaluations.
        """
        k = self.k
        vt = self.vt
        mux, muy, muz = ur / vt, vr / vt, wr / vt
        pb, qb = p / self.omega, q / self.omega
        mux2, muy2 = mux * mux, muy * muy
        mu2 = mux2 + muy2
        e1 = k.AB1 * dC + k.AB2_tw  # recurs in the thrust and the H force
        c0 = e1 * mu2 + k.AB3_2 * dC + k.AB4_tw2  # thrust of both rotors at zero inflow
        solve = self._inflow_arrays if self.arrays else self._inflow
        li = solve(c0 + k.AB2_2 * muz, k.AB2_2, mu2, muz)
        lam = li - muz
        pdA, pdB, qdA, qdB = pb * dA, pb * dB, qb * dA, qb * dB
        g = mux * pb + muy * qb
        e3 = k.AB3 * dC + k.AB4_tw
        mxy2 = 2 * mux * muy
        sT = c0 - k.AB2_2 * lam
        sH = (
            lam * mux * e1
            + k.AB2_4 * (3 * mux * pdA + mux * qdB + muy * pdB + muy * qdA)
            + k.B2sd2_2 * mux
            - k.AB3 * pb * dP
        )
        sY = (
            k.AB3 * qb * dP
            - lam * muy * e1
            - k.AB2_4 * (mux * pdB + mux * qdA + muy * pdA + 3 * muy * qdB)
            - k.B2sd2_2 * muy
        )
        sL = (
            k.AB2_4 * (3 * mux2 * dA + mxy2 * dB + muy2 * dA)
            - k.AB3_2 * mux * dP
            + k.AB4 * (dA - pb)
        )
        sM = (
            k.AB2_4 * (mux2 * dB + mxy2 * dA + 3 * muy2 * dB)
            - k.AB3_2 * muy * dP
            + k.AB4 * (dB - qb)
        )
        sQ = (
            k.B2sd2 * mu2
            - k.AB3 * dP * g
            - k.AB2_2 * lam * lam
            + lam * (k.AB3_2 * dC + k.AB4_tw2)
            + k.AB4 * (pb * (dA - pb) + qb * (dB - qb))
            + k.B4sd2_2
        )
        dH = lam * (k.AB1 * mux * dP + k.AB2_2 * pb - k.AB2 * dA) - pb * e3
        dY = qb * e3 - lam * (k.AB1 * muy * dP + k.AB2_2 * qb - k.AB2 * dB)
        dQ = k.AB3_2 * lam * dP - k.AB2 * lam * (mux * dA + muy * dB) - e3 * g
        fs, ms = self.fscale, self.mscale
        hs, hd = self.hub_sum, self.hub_diff  # (hu + hl) / 2, (hu - hl) / 2
        return (
            (
                -sH * fs,
                sY * fs,
                -sT * fs,
                sL * ms - fs * (hs * sY + hd * dY),  # hub offsets: r x F of each rotor
                sM * ms - fs * (hs * sH + hd * dH),
                dQ * ms,  # the rotors' reactions yaw by +s Q each
            ),
            li * vt,
            sQ * ms * self.omega,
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
