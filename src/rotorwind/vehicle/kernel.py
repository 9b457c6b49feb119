"""The analytic vehicle's x_dot = f(x, u, w) flattened into a few functions with its constants
hoisted: the simulator's right-hand side (issue 14).

`VehicleModel(P, AnalyticLoads(P)).evaluate` is the reference (one physics source for floats,
tensors and autograd, written as small functions); this is the same arithmetic for the two
back-ends that only integrate: scalars (the single-flight simulator, 4 calls per RK4 step,
20,000 for a 50 s flight at 100 Hz; compiled by numba, `evaluate_floats`, and called from the
compiled loop of `flight/sim_loop.py`) and float64 numpy arrays of B flights (the batched
simulator, `AnalyticRHS(arrays=True)`).  Every parameter product is computed once
(`Constants`), the two rotors enter as their sums and differences, and nothing is allocated but
the result tuples.  The frame, rotor and body functions below are written once for both: numpy
functions that numba compiles for scalars and numpy runs on arrays; only the inflow solve has
a scalar and an array form.  Agreement with the reference is tested to round-off
(tests/test_kernel.py).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from ..constants import G
from ..jit import jit
from .aero import _EPS
from .params import VehicleParams
from .rotor import _INFLOW_TOL

AUX_NAMES = ("v_R", "k", "gamma", "alpha", "V", "power")  # the simulator's logged aux order


class Constants(NamedTuple):
    """The kernel's parameter products (a tuple numba passes by value).  Rotor: the blade
    constants (BladeConstants, rotor.py) and twist tw, names saying the product (AB2_4 = A B2 /
    4, AB4_tw2 = 2 A B4 tw); the rest per unit mass or inertia (see `constants`)."""

    vt: float  # tip speed [m/s]
    omega: float  # rotor speed [rad/s]
    floor: float  # vortex-ring floor of d in the momentum equation
    iterations: int  # Newton steps of the inflow before the bisection fallback
    AB1: float
    AB2: float
    AB3: float
    AB4: float
    AB2_2: float
    AB2_4: float
    AB3_2: float
    AB2_tw: float
    AB4_tw: float
    AB4_tw2: float
    B2sd2: float
    B2sd2_2: float
    B4sd2_2: float
    f_m: float  # rotor force coefficient -> specific force [m/s^2]
    sx_t: float  # shroud: x, y force per unit mass and body airspeed, z force, pitch moment
    sx_V: float
    sz: float
    cm_w: float
    cm_t: float
    lL: float  # moments per unit inertia: rotors (sL, sY, dY / sM, sH, dH / dQ)
    lY: float
    ldY: float
    mM: float
    mH: float
    mdH: float
    nq: float
    jx: float  # gyroscopic
    jy: float
    jz: float
    dl: float  # shroud rate damping
    dm: float
    dn: float
    cm_l: float  # shroud pitch moment
    cm_m: float
    pscale: float  # torque coefficient -> shaft power [W]


def constants(params: VehicleParams) -> Constants:
    """The products of `params` that the kernel uses."""
    P, rp = params, params.rotor
    k, sp, tw = rp.blade_constants, P.shroud, rp.twist
    A, B1, B2, B3, B4, sd2 = k.A, k.B1, k.B2, k.B3, k.B4, k.sd / 2
    vt = rp.tip_speed
    fs = P.rho * rp.disc_area * vt * vt  # rotor force scale [N]
    ms = fs * rp.radius  # rotor moment scale [N m]
    hs = (rp.hub_z_upper + rp.hub_z_lower) / 2  # hub offsets: r x F of each rotor
    hd = (rp.hub_z_upper - rp.hub_z_lower) / 2
    m, (Ix, Iy, Iz) = P.mass, P.inertia
    S, D = P.area, P.diameter
    qS, qSD = 0.5 * P.rho * S, 0.5 * P.rho * S * D
    ram = -2 * sp.k_chi * (rp.disc_area / S)
    rl, rm, rn = sp.Cl_p * D / 2, sp.Cm_q * D / 2, sp.Cn_r * D / 2
    return Constants(
        vt, rp.omega, rp.vrs_min_inflow, int(rp.newton_iterations),
        A * B1, A * B2, A * B3, A * B4, 2 * A * B2, A * B2 / 4, 2 * A * B3,
        A * B2 * tw, A * B4 * tw, 2 * A * B4 * tw, B2 * sd2, 2 * B2 * sd2, 2 * B4 * sd2,
        fs / m, ram * qS / m, sp.f_x / S * qS / m, -sp.f_z / S * qS / m, sp.K_M, sp.h_m / D * ram,
        ms / Ix, fs * hs / Ix, fs * hd / Ix, ms / Iy, fs * hs / Iy, fs * hd / Iy, ms / Iz,
        (Iy - Iz) / Ix, (Iz - Ix) / Iy, (Ix - Iy) / Iz,
        rl * qSD / Ix, rm * qSD / Iy, rn * qSD / Iz, qSD / Ix, qSD / Iy,
        ms * rp.omega,
    )  # fmt: skip


# ---------------------------------------------------------------------- inflow
# _NEWTON: F(li) = li (2 d + c1) - c0 with d = sqrt(mu^2 + lam^2), lam = li - muz, has
# F' = 2 d + c1 + 2 t with t = li lam / d (0 on the floor d = floor), so the Newton step
# li - F / F' = (c0 / 2 + li t) / (d + c1 / 2 + t): 11 operations a step instead of 14


@jit
def unique_root(mu2, muz):
    """True where the momentum equation has one root: F' = 2 (mu^2 + lam^2 + li lam) / d
    + c1 >= 2 (mu^2 - muz^2 / 8) / d + c1 > 0 (and 2 floor + c1 on the floor), so F rises
    monotonically when 8 mu^2 >= muz^2 and any start finds the same root."""
    return 8 * mu2 >= muz * muz


@jit
def _residual(li, c0, c1, mu2, muz, floor):
    lam = li - muz
    return 2 * li * max(math.sqrt(mu2 + lam * lam), floor) + c1 * li - c0


@jit
def _bisect_float(li, c0, c1, mu2, muz, floor):
    """Where Newton cycled across the floor's kink: bisection on [0, h], then one step."""
    if abs(_residual(li, c0, c1, mu2, muz, floor)) <= _INFLOW_TOL * (1 + abs(c0)):
        return li
    h = c0 / (2 * floor + c1)
    lo, hi = min(0.0, h), max(0.0, h)
    for _ in range(80):
        mid = (lo + hi) / 2
        if _residual(mid, c0, c1, mu2, muz, floor) < 0:
            lo = mid
        else:
            hi = mid
    li, lam = (lo + hi) / 2, (lo + hi) / 2 - muz
    d = math.sqrt(mu2 + lam * lam)
    if d > floor:
        t = li * lam / d
        return (c0 / 2 + li * t) / (d + c1 / 2 + t)
    return c0 / (2 * floor + c1)


@jit
def inflow_float(c0, c1, mu2, muz, floor, iterations, warm):
    """solve_inflow (rotor.py) on scalars: Newton from the same start (or from warm, the last
    root, where the root is unique; NaN: no warm start), stopped at round-off, the bisection
    fallback where Newton did not converge."""
    li = warm
    if math.isnan(warm) or not unique_root(mu2, muz):
        li = (abs(c0) / 2 + 1e-6) ** 0.5 * (1.0 if c0 >= 0 else -1.0) + max(muz, 0.0)
    h0, h1 = c0 / 2, c1 / 2
    for _ in range(iterations + 1):
        lam = li - muz
        d = math.sqrt(mu2 + lam * lam)
        if d > floor:  # the Newton step li - F / F' rewritten, see _NEWTON
            t = li * lam / d
            new = (h0 + li * t) / (d + h1 + t)
        else:  # on the floor F is linear in li
            new = h0 / (floor + h1)
        if abs(new - li) <= 1e-15:
            return new
        li = new
    return _bisect_float(li, c0, c1, mu2, muz, floor)


# ---------------------------------------------------------------------- frame, rotors, body
# numpy functions on scalars (numba) or (B,) arrays (numpy); x, u, w index as sequences


@jit
def airspeed(x, w):
    """(trig of phi, theta, psi, body airspeed v - R^T w): the wind turned by psi into the
    heading frame, then by theta, phi."""
    phi, th, psi = x[3], x[4], x[5]
    cf, sf = np.cos(phi), np.sin(phi)
    ct, st = np.cos(th), np.sin(th)
    cp, sp = np.cos(psi), np.sin(psi)
    sfst, cfst, sfct, cfct = sf * st, cf * st, sf * ct, cf * ct
    ug, vg, wg = w[0], w[1], w[2]
    a, b = cp * ug + sp * vg, cp * vg - sp * ug
    ur = x[0] - (ct * a - st * wg)
    vr = x[1] - (sfst * a + cf * b + sfct * wg)
    wr = x[2] - (cfst * a - sf * b + cfct * wg)
    return (cf, sf, ct, st, cp, sp, sfst, cfst, sfct, cfct), ur, vr, wr


@jit
def inflow_inputs(c, ur, vr, wr, dC):
    """(mux, muy, muz, mu2, e1, c0): advance ratios and the thrust of both rotors at zero
    inflow c0; the momentum equation solved next is F(li) = li (2 d + c1) - (c0 + c1 muz),
    c1 = c.AB2_2."""
    vt = c.vt
    mux, muy, muz = ur / vt, vr / vt, wr / vt
    mu2 = mux * mux + muy * muy
    e1 = c.AB1 * dC + c.AB2_tw  # recurs in the thrust and the H force
    c0 = e1 * mu2 + c.AB3_2 * dC + c.AB4_tw2
    return mux, muy, muz, mu2, e1, c0


@jit
def rotors(c, mux, muy, muz, e1, c0, li, p, q, u, full):
    """coaxial_loads (rotor.py) as coefficients: (sT, sH, sY, sL, sM, dH, dY, dQ, sQ; sQ 0
    without `full`) for the inflow li; `body` scales them to loads.

    Only sums and differences of the two rotors' blade_coefficients enter the loads, and
    with th0 = dC +- dP, th1c = -dB, th1s = -+dA, s = +-1 they are short polynomials
    (expanded with sympy, regrouped by hand): sT, sH, ... = upper + lower, dH, dY, dQ =
    upper - lower.  ~100 operations for both rotors, against ~300 for two evaluations.
    """
    dA, dB, dC, dP = u[0], u[1], u[2], u[3]
    pb, qb = p / c.omega, q / c.omega
    mux2, muy2 = mux * mux, muy * muy
    mu2 = mux2 + muy2
    lam = li - muz
    pdA, qdB, pq = pb * dA, qb * dB, c.AB2_4 * (pb * dB + qb * dA)
    le, mdP, ndP = lam * e1, mux * dP, muy * dP
    e3 = c.AB3 * dC + c.AB4_tw
    mxy2 = 2 * mux * muy
    sT = c0 - c.AB2_2 * lam
    sH = mux * (le + c.B2sd2_2 + c.AB2_4 * (3 * pdA + qdB)) + muy * pq - c.AB3 * (pb * dP)
    sY = c.AB3 * (qb * dP) - muy * (le + c.B2sd2_2 + c.AB2_4 * (pdA + 3 * qdB)) - mux * pq
    sL = c.AB2_4 * ((3 * mux2 + muy2) * dA + mxy2 * dB) - c.AB3_2 * mdP + c.AB4 * (dA - pb)
    sM = c.AB2_4 * ((mux2 + 3 * muy2) * dB + mxy2 * dA) - c.AB3_2 * ndP + c.AB4 * (dB - qb)
    dH = lam * (c.AB1 * mdP + c.AB2_2 * pb - c.AB2 * dA) - pb * e3
    dY = qb * e3 - lam * (c.AB1 * ndP + c.AB2_2 * qb - c.AB2 * dB)
    g = mux * pb + muy * qb
    dQ = lam * (c.AB3_2 * dP - c.AB2 * (mux * dA + muy * dB)) - e3 * g
    sQ = 0.0 * mu2
    if full:  # the torque sum: shaft power only, logged, never integrated
        sQ = (
            c.B2sd2 * mu2
            - c.AB3 * dP * g
            - c.AB2_2 * lam * lam
            + lam * (c.AB3_2 * dC + c.AB4_tw2)
            + c.AB4 * (pb * (dA - pb) + qb * (dB - qb))
            + c.B4sd2_2
        )
    return sT, sH, sY, sL, sM, dH, dY, dQ, sQ


@jit
def body(c, x, trig, ur, vr, wr, coef, li, full):
    """(x_dot (12), specific force (3) [m/s^2], aux (AUX_NAMES; zeros without `full`)) from
    the airspeed, the rotors' coefficients and the inflow li."""
    uu, vv, ww, p, q, r = x[0], x[1], x[2], x[6], x[7], x[8]
    cf, sf, ct, st, cp, sp, sfst, cfst, sfct, cfct = trig
    sT, sH, sY, sL, sM, dH, dY, dQ, sQ = coef
    v_R = li * c.vt
    # flow (aero.py) and shroud (shroud.py) without the flow angles: with ca = vh / V,
    # sa = wr / V, k = V / t (t = the through-flow) and vf^2 = vh^2 + t^2, the coefficients
    # times their dynamic pressure reduce to X = ur (ram t - f_x V) qS / S, Z = -f_z V wr
    # qS / S, and the pitch moment to (K_M wr - ram h_m t / D) qS D (ur, -vr) in (M, L)
    vh2 = ur * ur + vr * vr + _EPS * _EPS
    V = np.sqrt(vh2 + wr * wr)
    through = np.maximum(abs(v_R - wr), 1e-3)
    vf = np.sqrt(vh2 + through * through)
    cxy = c.sx_t * through - c.sx_V * V
    cmr = c.cm_w * wr - c.cm_t * through
    f_m = c.f_m
    ax = ur * cxy - f_m * sH
    ay = vr * cxy + f_m * sY
    az = c.sz * V * wr - f_m * sT
    pdot = c.jx * q * r + c.lL * sL - c.lY * sY - c.ldY * dY + (c.dl * p * vf - c.cm_l * vr * cmr)
    qdot = c.jy * p * r + c.mM * sM - c.mH * sH - c.mdH * dH + (c.cm_m * ur * cmr + c.dm * q * vf)
    rdot = c.jz * p * q + c.nq * dQ + c.dn * r * vf  # the rotors' reactions yaw by +s Q each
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
    zero = 0.0 * V
    aux = (zero, zero, zero, zero, zero, zero)
    if full:
        alpha = np.arctan2(wr, np.sqrt(vh2))
        aux = (v_R, V / through, V / c.vt, alpha, V, sQ * c.pscale)
    return xdot, (ax, ay, az), aux


@jit
def evaluate_floats(c, x, u, w, warm, full):
    """(x_dot, specific force, aux, inflow root) at one state x (12), controls u (4) [rad], NED
    wind w (3) [m/s]; warm: the last root as Newton's start (NaN: none).  Aux is zeros
    without `full` (an RK4 stage)."""
    trig, ur, vr, wr = airspeed(x, w)
    mux, muy, muz, mu2, e1, c0 = inflow_inputs(c, ur, vr, wr, u[2])
    li = inflow_float(c0 + c.AB2_2 * muz, c.AB2_2, mu2, muz, c.floor, c.iterations, warm)
    coef = rotors(c, mux, muy, muz, e1, c0, li, x[6], x[7], u, full)
    xdot, acc, aux = body(c, x, trig, ur, vr, wr, coef, li, full)
    return xdot, acc, aux, li


def _py(fn):
    """The Python function behind a compiled one (itself without numba)."""
    return getattr(fn, "py_func", fn)


class AnalyticRHS:
    """x_dot, specific force and aux of the analytic vehicle, on floats or (B,) arrays.

    warm_start: each inflow solve starts from the previous call's root wherever the root is
    unique (see `unique_root`), which saves two of the six Newton steps between RK4 stages; for
    one integrated flight (a kernel per flight or per chunk of flights, calls in time order)."""

    _unique = staticmethod(_py(unique_root))

    def __init__(self, params: VehicleParams, arrays: bool = False, warm_start: bool = False):
        self.params, self.arrays = params, arrays
        self.warm_start, self.last_li = warm_start, None
        self.c = self.k = constants(params)  # k: the rotor's products by name
        self.vt, self.omega = self.c.vt, self.c.omega
        self.floor, self.iterations = self.c.floor, self.c.iterations

    def evaluate(self, x, u, w, full=True):
        """(x_dot (12), specific force (3) [m/s^2], aux (AUX_NAMES)) for state x (12), controls
        u (4) [rad], NED wind w (3) [m/s], as sequences of floats or of (B,) arrays; x_dot
        alone with full=False (an RK4 stage)."""
        if self.arrays:
            return self._evaluate_arrays(x, u, w, full)
        warm = self.last_li if self.warm_start and self.last_li is not None else math.nan
        xdot, acc, aux, li = evaluate_floats(
            self.c, _floats(x, 12), _floats(u, 4), _floats(w, 3), warm, full
        )
        if self.warm_start:
            self.last_li = li
        return (xdot, acc, aux) if full else xdot

    def _evaluate_arrays(self, x, u, w, full):
        """The same functions as Python on (B,) arrays (numpy runs them; their compiled forms
        are for scalars)."""
        c = self.c
        trig, ur, vr, wr = _py(airspeed)(x, w)
        mux, muy, muz, mu2, e1, c0 = _py(inflow_inputs)(c, ur, vr, wr, u[2])
        li = self._inflow_arrays(c0 + c.AB2_2 * muz, c.AB2_2, mu2, muz)
        coef = _py(rotors)(c, mux, muy, muz, e1, c0, li, x[6], x[7], u, full)
        xdot, acc, aux = _py(body)(c, x, trig, ur, vr, wr, coef, li, full)
        return (xdot, acc, aux) if full else xdot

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


def _floats(v, n: int) -> tuple:
    """v's first n entries as a tuple of floats (one compiled signature whatever the input)."""
    return tuple([float(a) for a in v[:n]])
