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
    """x_dot, specific force and aux of the analytic vehicle, on floats or (B,) arrays.

    warm_start: each inflow solve starts from the previous call's root wherever the root is
    unique (see `_unique`), which saves two of the six Newton steps between RK4 stages; for one
    integrated flight (a kernel per flight or per chunk of flights, calls in time order)."""

    def __init__(self, params: VehicleParams, arrays: bool = False, warm_start: bool = False):
        self.params, self.arrays = params, arrays
        self.xp = _Arrays if arrays else _Floats
        self.warm_start, self.last_li = warm_start, None
        P, rp = params, params.rotor
        k, sp = rp.blade_constants, P.shroud
        vt = rp.tip_speed
        self.vt, self.omega = vt, rp.omega
        self.floor, self.iterations = rp.vrs_min_inflow, rp.newton_iterations
        self.k = _RotorConstants(k, rp.twist)
        fs = P.rho * rp.disc_area * vt * vt  # rotor force scale [N]
        ms = fs * rp.radius  # rotor moment scale [N m]
        hs = (rp.hub_z_upper + rp.hub_z_lower) / 2  # hub offsets: r x F of each rotor
        hd = (rp.hub_z_upper - rp.hub_z_lower) / 2
        m, (Ix, Iy, Iz) = P.mass, P.inertia
        S, D = P.area, P.diameter
        qS, qSD = 0.5 * P.rho * S, 0.5 * P.rho * S * D
        ram = -2 * sp.k_chi * (rp.disc_area / S)
        rl, rm, rn = sp.Cl_p * D / 2, sp.Cm_q * D / 2, sp.Cn_r * D / 2
        self.f_m = fs / m  # rotor force coefficient -> specific force [m/s^2]
        # shroud (see evaluate): x, y force per unit mass and body airspeed, z force, pitch moment
        self.sx_t, self.sx_V, self.sz = ram * qS / m, sp.f_x / S * qS / m, -sp.f_z / S * qS / m
        self.cm_w, self.cm_t = sp.K_M, sp.h_m / D * ram
        # moments per unit inertia: rotors (sL, sY, dY / sM, sH, dH / dQ), gyroscopic, shroud
        self.lm = ((ms / Ix, fs * hs / Ix, fs * hd / Ix), (ms / Iy, fs * hs / Iy, fs * hd / Iy))
        self.nq = ms / Iz
        self.gyro = ((Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz)
        self.damp = (rl * qSD / Ix, rm * qSD / Iy, rn * qSD / Iz)
        self.cm_l, self.cm_m = qSD / Ix, qSD / Iy
        self.pscale = ms * rp.omega  # torque coefficient -> shaft power [W]

    # ------------------------------------------------------------------ inflow
    # _NEWTON: F(li) = li (2 d + c1) - c0 with d = sqrt(mu^2 + lam^2), lam = li - muz, has
    # F' = 2 d + c1 + 2 t with t = li lam / d (0 on the floor d = floor), so the Newton step
    # li - F / F' = (c0 / 2 + li t) / (d + c1 / 2 + t): 11 operations a step instead of 14

    @staticmethod
    def _unique(mu2, muz):
        """True where the momentum equation has one root: F' = 2 (mu^2 + lam^2 + li lam) / d
        + c1 >= 2 (mu^2 - muz^2 / 8) / d + c1 > 0 (and 2 floor + c1 on the floor), so F rises
        monotonically when 8 mu^2 >= muz^2 and any start finds the same root."""
        return 8 * mu2 >= muz * muz

    def _inflow(self, c0, c1, mu2, muz):
        """solve_inflow (rotor.py) on floats: Newton from the same start (or the last root,
        see warm_start), stopped at round-off, the bisection fallback where Newton did not
        converge."""
        floor = self.floor
        li = self.last_li
        if li is None or not self._unique(mu2, muz):
            li = (abs(c0) / 2 + 1e-6) ** 0.5 * (1.0 if c0 >= 0 else -1.0) + max(muz, 0.0)
        h0, h1 = c0 / 2, c1 / 2
        for _ in range(self.iterations + 1):
            lam = li - muz
            d = math.sqrt(mu2 + lam * lam)
            if d > floor:  # the Newton step li - F / F' rewritten, see _NEWTON
                t = li * lam / d
                new = (h0 + li * t) / (d + h1 + t)
            else:  # on the floor F is linear in li
                new = h0 / (floor + h1)
            if abs(new - li) <= 1e-15:
                li = new
                break
            li = new
        else:
            li = self._bisect_float(li, c0, c1, mu2, muz)
        if self.warm_start:
            self.last_li = li
        return li

    def _bisect_float(self, li, c0, c1, mu2, muz):
        """Where Newton cycled across the floor's kink: bisection on [0, h], then one step."""
        floor = self.floor

        def residual(li):
            lam = li - muz
            return 2 * li * max(math.sqrt(mu2 + lam * lam), floor) + c1 * li - c0

        if abs(residual(li)) <= _INFLOW_TOL * (1 + abs(c0)):
            return li
        h = c0 / (2 * floor + c1)
        lo, hi = min(0.0, h), max(0.0, h)
        for _ in range(80):
            mid = (lo + hi) / 2
            lo, hi = (mid, hi) if residual(mid) < 0 else (lo, mid)
        li, lam = (lo + hi) / 2, (lo + hi) / 2 - muz
        d = math.sqrt(mu2 + lam * lam)
        if d > floor:
            t = li * lam / d
            return (c0 / 2 + li * t) / (d + c1 / 2 + t)
        return c0 / (2 * floor + c1)

    def _inflow_arrays(self, c0, c1, mu2, muz):
        """The same on (B,) arrays: Newton steps until every flight's step is at round-off (at
        most iterations + 1; a converged flight stays at its root), then the bisection where
        the residual is still large."""
        floor = self.floor
        h0, h1 = c0 / 2, c1 / 2  # the Newton step as in _NEWTON

        def step_free(li):  # no flight on the floor (d >= mu > floor)
            lam = li - muz
            d = np.sqrt(mu2 + lam * lam)
            t = li * lam / d
            return (h0 + li * t) / (d + h1 + t)

        def step_floor(li):
            lam = li - muz
            d_raw = np.sqrt(mu2 + lam * lam)
            d = np.maximum(d_raw, floor)
            t = np.where(d_raw > floor, li * lam / d, 0.0)
            return (h0 + li * t) / (d + h1 + t)

        li = self._start_arrays(c0, mu2, muz)
        step = step_free if mu2.min() > floor * floor else step_floor
        done = False
        for _ in range(self.iterations + 1):
            new = step(li)
            done = np.abs(new - li).max() <= 1e-15  # every flight at round-off, as the floats stop
            li = new
            if done:
                break
        if not done:
            li = self._bisect_arrays(li, step_floor, c0, c1, mu2, muz)
        if self.warm_start:
            self.last_li = li
        return li

    def _start_arrays(self, c0, mu2, muz):
        """The Newton start per flight: the last root where it is unique, else solve_inflow's."""
        warm = self.last_li
        if warm is not None and warm.shape == c0.shape:
            unique = self._unique(mu2, muz)
            if unique.all():
                return warm
        cold = np.sqrt(np.abs(c0) / 2 + 1e-6) * np.where(c0 >= 0, 1.0, -1.0) + np.maximum(muz, 0.0)
        if warm is None or warm.shape != c0.shape:
            return cold
        return np.where(unique, warm, cold)

    def _bisect_arrays(self, li, step, c0, c1, mu2, muz):
        floor = self.floor

        def residual(li):
            lam = li - muz
            return 2 * li * np.maximum(np.sqrt(mu2 + lam * lam), floor) + c1 * li - c0

        bad = np.abs(residual(li)) > _INFLOW_TOL * (1 + np.abs(c0))
        if not bad.any():
            return li
        h = c0 / (2 * floor + c1)
        lo, hi = np.minimum(h, 0.0), np.maximum(h, 0.0)
        for _ in range(80):
            mid = (lo + hi) / 2
            neg = residual(mid) < 0
            lo, hi = np.where(neg, mid, lo), np.where(neg, hi, mid)
        return np.where(bad, step((lo + hi) / 2), li)

    # ------------------------------------------------------------------ loads

    def _rotors(self, ur, vr, wr, p, q, dA, dB, dC, dP, full=True):
        """coaxial_loads (rotor.py) as coefficients: (sT, sH, sY, sL, sM, dH, dY, dQ, lambda_i,
        sQ or None without `full`); evaluate scales them to loads.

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
        pdA, qdB, pq = pb * dA, qb * dB, k.AB2_4 * (pb * dB + qb * dA)
        le, mdP, ndP = lam * e1, mux * dP, muy * dP
        e3 = k.AB3 * dC + k.AB4_tw
        mxy2 = 2 * mux * muy
        sT = c0 - k.AB2_2 * lam
        sH = mux * (le + k.B2sd2_2 + k.AB2_4 * (3 * pdA + qdB)) + muy * pq - k.AB3 * (pb * dP)
        sY = k.AB3 * (qb * dP) - muy * (le + k.B2sd2_2 + k.AB2_4 * (pdA + 3 * qdB)) - mux * pq
        sL = k.AB2_4 * ((3 * mux2 + muy2) * dA + mxy2 * dB) - k.AB3_2 * mdP + k.AB4 * (dA - pb)
        sM = k.AB2_4 * ((mux2 + 3 * muy2) * dB + mxy2 * dA) - k.AB3_2 * ndP + k.AB4 * (dB - qb)
        dH = lam * (k.AB1 * mdP + k.AB2_2 * pb - k.AB2 * dA) - pb * e3
        dY = qb * e3 - lam * (k.AB1 * ndP + k.AB2_2 * qb - k.AB2 * dB)
        g = mux * pb + muy * qb
        dQ = lam * (k.AB3_2 * dP - k.AB2 * (mux * dA + muy * dB)) - e3 * g
        sQ = None
        if full:  # the torque sum: shaft power only, logged, never integrated
            sQ = (
                k.B2sd2 * mu2
                - k.AB3 * dP * g
                - k.AB2_2 * lam * lam
                + lam * (k.AB3_2 * dC + k.AB4_tw2)
                + k.AB4 * (pb * (dA - pb) + qb * (dB - qb))
                + k.B4sd2_2
            )
        return sT, sH, sY, sL, sM, dH, dY, dQ, li, sQ

    def evaluate(self, x, u, w, full=True):
        """(x_dot (12), specific force (3) [m/s^2], aux (AUX_NAMES)) for state x (12), controls
        u (4) [rad], NED wind w (3) [m/s], as sequences of floats or of (B,) arrays; x_dot
        alone with full=False (an RK4 stage)."""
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
        sfst, cfst, sfct, cfct = sf * st, cf * st, sf * ct, cf * ct
        # body airspeed v - R^T w: the wind turned by psi into the heading frame, then by th, phi
        ug, vg, wg = w
        a, b = cp * ug + sp * vg, cp * vg - sp * ug
        ur = uu - (ct * a - st * wg)
        vr = vv - (sfst * a + cf * b + sfct * wg)
        wr = ww - (cfst * a - sf * b + cfct * wg)
        sT, sH, sY, sL, sM, dH, dY, dQ, li, sQ = self._rotors(ur, vr, wr, p, q, *u, full)
        v_R = li * self.vt
        # flow (aero.py) and shroud (shroud.py) without the flow angles: with ca = vh / V,
        # sa = wr / V, k = V / t (t = the through-flow) and vf^2 = vh^2 + t^2, the coefficients
        # times their dynamic pressure reduce to X = ur (ram t - f_x V) qS / S, Z = -f_z V wr
        # qS / S, and the pitch moment to (K_M wr - ram h_m t / D) qS D (ur, -vr) in (M, L)
        vh2 = ur * ur + vr * vr + _EPS * _EPS
        V = xp.sqrt(vh2 + wr * wr)
        through = xp.maximum(abs(v_R - wr), 1e-3)
        vf = xp.sqrt(vh2 + through * through)
        cxy = self.sx_t * through - self.sx_V * V
        cmr = self.cm_w * wr - self.cm_t * through
        f_m = self.f_m
        ax = ur * cxy - f_m * sH
        ay = vr * cxy + f_m * sY
        az = self.sz * V * wr - f_m * sT
        (lL, lY, ldY), (mM, mH, mdH) = self.lm
        jx, jy, jz = self.gyro
        dl, dm, dn = self.damp
        pdot = jx * q * r + lL * sL - lY * sY - ldY * dY + (dl * p * vf - self.cm_l * vr * cmr)
        qdot = jy * p * r + mM * sM - mH * sH - mdH * dH + (self.cm_m * ur * cmr + dm * q * vf)
        rdot = jz * p * q + self.nq * dQ + dn * r * vf  # the rotors' reactions yaw by +s Q each
        sq_cr = sf * q + cf * r
        n1 = ct * uu + sfst * vv + cfst * ww  # R v in the heading frame, then turned by psi
        e1 = cf * vv - sf * ww
        xdot = (
            ax - G * st - q * ww + r * vv,
            ay + G * sfct - r * uu + p * ww,
            az + G * cfct - p * vv + q * uu,
            p + sq_cr * (st / ct),
            cf * q - sf * r,
            sq_cr / ct,
            pdot,
            qdot,
            rdot,
            cp * n1 - sp * e1,
            sp * n1 + cp * e1,
            sfct * vv + cfct * ww - st * uu,
        )
        if not full:
            return xdot
        alpha = xp.atan2(wr, xp.sqrt(vh2))
        return xdot, (ax, ay, az), (v_R, V / through, V / self.vt, alpha, V, sQ * self.pscale)
