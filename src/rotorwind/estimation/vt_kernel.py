"""The network accelerometer model g_NN and its wind Jacobian, compiled (numba), for the
batched VT (issue 14).

The torch model (`nn_model.NetworkLoads` through `VehicleModel.specific_force`) costs ~435
tensor operations forward and reverse per call: at 1000 flights a call is still mostly
per-operation overhead (~12 us a flight-sample), and at large batches its arithmetic is
memory-bound (~5 us).  This module evaluates the same function sample by sample in compiled
loops: g at (x, u, w) and J = dg/dw in forward mode, each intermediate a dual number
(value, d/du_r, d/dv_r, d/dw_r) in the air-relative velocity (the networks carry their
derivatives in their two inputs), then J = -(dg/dv_r) R_bi.  One pass a sample, no graph, no
temporaries.  It is a second implementation of the network model's force path, held to it by
`tests/test_vt_kernel.py` (g and J against autograd, the batched VT against the torch
sequential solver), and used only where it is that model: network loads with folded
two-hidden-layer networks and the operating-point schedule (`NetworkKernel.for_model` returns
None otherwise, and the VT keeps the torch path).

Inflow: the fixed Newton iterations and bisection fallback of `rotor.solve_inflow`, and the
derivative of its last step from the converged point (what autograd differentiates there).
"""

from __future__ import annotations

import math

import numpy as np
import torch

try:
    import numba
except ImportError:  # the VT falls back to the torch model (`batch_kernel: auto`)
    numba = None

EPS = 1e-6  # aero.flow's regularisation of |v_h| [m/s]
INFLOW_TOL = 1e-13  # rotor._INFLOW_TOL
THROUGH_MIN = 1e-3  # aero.velocity_parameter's floor on |v_R - w_r| [m/s]
BISECT_STEPS = 80  # rotor._bisect
# prm: the model's scalars, by index
MASS, RHO, AREA, DIAM, FS, VT, OMEGA, FLOOR, ITER, TURNED, V_LO, V_HI, M_POW = range(13)
N_PRM = 13


def available() -> bool:
    """Whether numba is importable (the kernel is compiled on first use and cached on disk)."""
    return numba is not None


# error_model "numpy": IEEE division (inf/nan, as torch) instead of Python's ZeroDivisionError
# checks, which branch at every division and keep LLVM from vectorising the loops
_OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}


def _jit(fn):
    return numba.njit(**_OPTIONS)(fn) if numba is not None else fn


def _inline(fn):
    return numba.njit(inline="always", **_OPTIONS)(fn) if numba is not None else fn


# -- dual numbers (value, d/du_r, d/dv_r, d/dw_r) ------------------------------------------------
@_inline
def _add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3])


@_inline
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3])


@_inline
def _mul(a, b):
    return (
        a[0] * b[0],
        a[1] * b[0] + a[0] * b[1],
        a[2] * b[0] + a[0] * b[2],
        a[3] * b[0] + a[0] * b[3],
    )


@_inline
def _div(a, b):
    v = a[0] / b[0]
    return (v, (a[1] - v * b[1]) / b[0], (a[2] - v * b[2]) / b[0], (a[3] - v * b[3]) / b[0])


@_inline
def _scale(k, a):
    return (k * a[0], k * a[1], k * a[2], k * a[3])


@_inline
def _sqrt(a):
    v = math.sqrt(a[0])
    h = 0.5 / v
    return (v, h * a[1], h * a[2], h * a[3])


@_inline
def _const(v):
    return (v, 0.0, 0.0, 0.0)


@_inline
def _rot(x, y, c, s):
    """(x c - y s, x s + y c): `aero.to_body` / `schedule.rows_to_body` on one pair."""
    return _sub(_mul(x, c), _mul(y, s)), _add(_mul(x, s), _mul(y, c))


# -- the model ------------------------------------------------------------------------------------
def _jit_fast(fn):
    """`_jit` letting LLVM reorder sums (vectorised dot products): ~1e-16 relative changes."""
    flags = {"reassoc", "contract"}
    return numba.njit(fastmath=flags, **_OPTIONS)(fn) if numba is not None else fn


# tanh in vectorisable arithmetic (libm's costs ~60 ns a call here, 160 calls a sample):
# Cephes' tanh, the rational P/Q below |x| = 0.625 and 1 - 2 / (exp(2|x|) + 1) above, with
# Cephes' exp (Pade form, 2^n by an integer shift; |x| <= 21, where tanh is 1 to double
# precision).  Measured against numpy.tanh on 220,000 points in [-30, 30]: 2.2e-16 relative.
_TP = (-9.64399179425052238628e-1, -9.92877231001918586564e1, -1.61468768441708447952e3)
_TQ = (1.12811678491632931402e2, 2.23548839060100448583e3, 4.84406305325125486048e3)
_EP = (1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1)
_EQ = (3.00198505138664455042e-6, 2.52448340349684104192e-3, 2.27265548208155028766e-1, 2.0)
_LN2_HI, _LN2_LO, _LOG2E = 6.93145751953125e-1, 1.42860682030941723212e-6, 1.4426950408889634


@_jit_fast
def tanh_inplace(z):
    """z <- tanh(z) for a 1-D float64 array (see above)."""
    p0, p1, p2 = _TP
    q0, q1, q2 = _TQ
    e0, e1, e2 = _EP
    f0, f1, f2, f3 = _EQ
    for j in range(z.shape[0]):
        x = z[j]
        a = min(abs(x), 21.0)
        zz = x * x
        small = x + x * zz * (((p0 * zz + p1) * zz + p2) / (((zz + q0) * zz + q1) * zz + q2))
        y = 2.0 * a
        n = int(_LOG2E * y + 0.5)
        g = (y - n * _LN2_HI) - n * _LN2_LO
        gg = g * g
        p = g * ((e0 * gg + e1) * gg + e2)
        ex = (1.0 + 2.0 * (p / ((((f0 * gg + f1) * gg + f2) * gg + f3) - p))) * float(1 << n)
        big = math.copysign(1.0 - 2.0 / (ex + 1.0), x)
        z[j] = small if a < 0.625 else big


@_jit_fast
def _net(a, b, w0, b0, w1t, b1, w2, c, h1, h2, out):
    """Folded two-hidden-layer tanh networks (`export._fused`, L of them; w1t layer 2
    transposed, (L, out, in)) at duals a, b: out[i] (i < 3) the three force columns as duals;
    h1, h2 (3, L H) scratch (value, d/da, d/db of each layer).  Each network's inputs carry
    2 directions, chained to the duals' 3 at the end."""
    L, H = w1t.shape[0], w1t.shape[1]
    for j in range(L * H):
        h1[0, j] = a[0] * w0[0, j] + b[0] * w0[1, j] + b0[j]
    tanh_inplace(h1[0])
    for j in range(L * H):
        s = 1.0 - h1[0, j] * h1[0, j]
        h1[1, j], h1[2, j] = s * w0[0, j], s * w0[1, j]
    for n in range(L):
        base = n * H
        for o in range(H):
            z0, za, zb = b1[n, o], 0.0, 0.0
            for i in range(H):
                wv = w1t[n, o, i]
                z0 += h1[0, base + i] * wv
                za += h1[1, base + i] * wv
                zb += h1[2, base + i] * wv
            h2[0, base + o], h2[1, base + o], h2[2, base + o] = z0, za, zb
    tanh_inplace(h2[0])
    y00, y01, y02, y10, y11, y12, y20, y21, y22 = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    for n in range(L):
        for o in range(H):
            j = n * H + o
            t = h2[0, j]
            s = 1.0 - t * t
            ta, tb = s * h2[1, j], s * h2[2, j]
            w20, w21, w22 = w2[n, o, 0], w2[n, o, 1], w2[n, o, 2]
            y00, y01, y02 = y00 + t * w20, y01 + ta * w20, y02 + tb * w20
            y10, y11, y12 = y10 + t * w21, y11 + ta * w21, y12 + tb * w21
            y20, y21, y22 = y20 + t * w22, y21 + ta * w22, y22 + tb * w22
    for k, v, da, db in ((0, y00, y01, y02), (1, y10, y11, y12), (2, y20, y21, y22)):
        out[k, 0] = v + c[k]
        for e in range(1, 4):
            out[k, e] = da * a[e] + db * b[e]


@_jit_fast
def _terms(V, alpha, xs, prm, knots, inner, C3, Wt, f, out):
    """`OperatingSchedule.terms` for the rows (0, 1, 2): out[0:3] the flow-part offset a,
    out[3:6] the body-fixed rest b (not yet turned), duals; xs (7, 4) the inputs as duals,
    Wt the plan's W transposed (n - 1, 6, F), f (F, 4) scratch for the features."""
    lo, hi = prm[V_LO], prm[V_HI]
    inside = 1.0 if lo <= V[0] <= hi else 0.0
    vc = min(max(V[0], lo), hi)
    k = 0
    for i in range(inner.shape[0]):  # torch.bucketize(right=True): inner knots <= v
        if inner[i] <= vc:
            k = i + 1
    t = (vc - knots[k], V[1] * inside, V[2] * inside, V[3] * inside)
    t2 = _mul(t, t)
    T = (_mul(t2, t), t2, t, _const(1.0))
    a0, dlo, dhi = _const(0.0), _const(0.0), _const(0.0)
    for i in range(4):
        a0 = _add(a0, _scale(C3[k, i, 0], T[i]))
        dlo = _add(dlo, _scale(C3[k, i, 1], T[i]))
        dhi = _add(dhi, _scale(C3[k, i, 2], T[i]))
    d = _sub(alpha, a0)
    if dhi[0] < d[0]:  # torch.minimum then torch.maximum: the clamped bound's derivative
        d = dhi
    if d[0] < dlo[0]:
        d = dlo
    m = int(prm[M_POW])
    for i in range(4):  # features: T_i d^j (4 m), then T_i x_j (28)
        Ti = T[i]
        pv = _const(1.0)
        for j in range(m):
            fv = _mul(Ti, pv)
            for e in range(4):
                f[i * m + j, e] = fv[e]
            pv = _mul(pv, d)
        for j in range(7):
            fv = _mul(Ti, (xs[j, 0], xs[j, 1], xs[j, 2], xs[j, 3]))
            for e in range(4):
                f[4 * m + i * 7 + j, e] = fv[e]
    F = 4 * m + 28
    for o in range(6):
        s0, s1, s2, s3 = 0.0, 0.0, 0.0, 0.0
        for col in range(F):
            wv = Wt[k, o, col]
            s0 += f[col, 0] * wv
            s1 += f[col, 1] * wv
            s2 += f[col, 2] * wv
            s3 += f[col, 3] * wv
        out[o, 0], out[o, 1], out[o, 2], out[o, 3] = s0, s1, s2, s3


@_jit
def _newton_step(li, c0, mu2, muz, floor):
    """One step of `rotor.solve_inflow` (c1 = 0), values only."""
    lam = li - muz
    d_raw = math.sqrt(mu2 + lam * lam)
    d = max(d_raw, floor)
    F = 2 * li * d - c0
    act = 1.0 if d_raw > floor else 0.0
    return li - F / (2 * d + 2 * li * lam / d * act)


@_jit
def _residual(li, c0, mu2, muz, floor):
    lam = li - muz
    return 2 * li * max(math.sqrt(mu2 + lam * lam), floor) - c0


@_jit
def _inflow(c0, mu2, muz, floor, iterations):
    """lambda_i as a dual: `rotor.solve_inflow` with thrust coefficient c0 (c1 = 0)."""
    sg = c0[0] + 1e-12
    li = math.sqrt(abs(c0[0]) / 2 + 1e-6) * (1.0 if sg > 0 else (-1.0 if sg < 0 else 0.0))
    li = li + max(muz[0], 0.0)
    for _ in range(iterations):
        li = _newton_step(li, c0[0], mu2[0], muz[0], floor)
    if abs(_residual(li, c0[0], mu2[0], muz[0], floor)) > INFLOW_TOL * (1 + abs(c0[0])):
        h = c0[0] / (2 * floor)
        lo, hi = min(h, 0.0), max(h, 0.0)
        for _ in range(BISECT_STEPS):
            mid = (lo + hi) / 2
            if _residual(mid, c0[0], mu2[0], muz[0], floor) < 0:
                lo = mid
            else:
                hi = mid
        li = (lo + hi) / 2
    # the differentiable last step from the converged li (a constant)
    L = _const(li)
    lam = _sub(L, muz)
    d_raw = _sqrt(_add(mu2, _mul(lam, lam)))
    d = d_raw if d_raw[0] >= floor else _const(floor)
    F = _sub(_scale(2 * li, d), c0)
    act = 1.0 if d_raw[0] > floor else 0.0
    Dn = _add(_scale(2.0, d), _scale(act, _div(_scale(2 * li, lam), d)))
    return _sub(L, _div(F, Dn))


@_jit
def _dual(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3])


@_jit
def _sample(x, u, w, prm, knots, inner, C3, W, rot, shr, srate, box, work, res):
    """g (res[0:3]) and J = dg/dw (res[3:12], row-major) at one sample; returns a bit mask of
    the network inputs outside the training box (1 alpha, 2 k, 4 gamma).  The torch model's
    arithmetic (`NetworkLoads.__call__`, forces only), each line on duals."""
    tmp, h1, h2, f = work
    cf, sf = math.cos(x[3]), math.sin(x[3])
    ct, st = math.cos(x[4]), math.sin(x[4])
    cp, sp = math.cos(x[5]), math.sin(x[5])
    R = (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )
    ur = (x[0] - (R[0][0] * w[0] + R[1][0] * w[1] + R[2][0] * w[2]), 1.0, 0.0, 0.0)
    vr = (x[1] - (R[0][1] * w[0] + R[1][1] * w[1] + R[2][1] * w[2]), 0.0, 1.0, 0.0)
    wr = (x[2] - (R[0][2] * w[0] + R[1][2] * w[1] + R[2][2] * w[2]), 0.0, 0.0, 1.0)
    p, q, r = x[6], x[7], x[8]
    # aero.flow
    vh = _sqrt(_add(_add(_mul(ur, ur), _mul(vr, vr)), _const(EPS * EPS)))
    V = _sqrt(_add(_mul(vh, vh), _mul(wr, wr)))
    den = vh[0] * vh[0] + wr[0] * wr[0]
    alpha = (
        math.atan2(wr[0], vh[0]),
        (vh[0] * wr[1] - wr[0] * vh[1]) / den,
        (vh[0] * wr[2] - wr[0] * vh[2]) / den,
        (vh[0] * wr[3] - wr[0] * vh[3]) / den,
    )
    cb, sb = _div(ur, vh), _div(vr, vh)
    vt = prm[VT]
    gamma = (V[0] / vt, V[1] / vt, V[2] / vt, V[3] / vt)
    # schedule inputs ((p, q, r)/Omega, controls), turned into the in-plane wind frame
    om = prm[OMEGA]
    xi = (p / om, q / om, r / om, u[0], u[1], u[2], u[3])
    for j in range(7):
        tmp[j, 0], tmp[j, 1], tmp[j, 2], tmp[j, 3] = xi[j], 0.0, 0.0, 0.0
    turned = prm[TURNED] > 0.5
    c, s = _const(1.0), _const(0.0)
    if turned:  # schedule._direction: (1, 0) where the horizontal flow is ~0
        none = 1.0 if cb[0] * cb[0] + sb[0] * sb[0] < 0.5 else 0.0
        c = _add(_scale(1.0 - none, cb), _const(none))
        s = _scale(1.0 - none, sb)
        for i in (0, 3):
            a_, b_ = _const(xi[i]), _const(xi[i + 1])
            xa = _add(_mul(c, a_), _mul(s, b_))
            xb = _sub(_mul(c, b_), _mul(s, a_))
            for e in range(4):
                tmp[i, e], tmp[i + 1, e] = xa[e], xb[e]
    ab = tmp[7:13]
    _terms(V, alpha, tmp[0:7], prm, knots, inner, C3, W, f, ab)
    b0, b1, b2 = _dual(ab, 3), _dual(ab, 4), _dual(ab, 5)
    if turned:
        b0, b1 = _rot(b0, b1, c, s)
    nn = tmp[13:16]
    _net(alpha, gamma, rot[0], rot[1], rot[2], rot[3], rot[4], rot[5], h1, h2, nn)
    fx, fy = _add(_dual(nn, 0), _dual(ab, 0)), _add(_dual(nn, 1), _dual(ab, 1))
    fz = _add(_dual(nn, 2), _dual(ab, 2))
    bx, by = _rot(fx, fy, cb, sb)
    cx, cy, cz = _add(bx, b0), _add(by, b1), _add(fz, b2)
    # inflow and the shroud's velocity parameter (aero.velocity_parameter)
    mu2 = _add(_mul(ur, ur), _mul(vr, vr))
    vt2 = vt * vt
    mu2 = (mu2[0] / vt2, mu2[1] / vt2, mu2[2] / vt2, mu2[3] / vt2)
    muz = (wr[0] / vt, 0.0, 0.0, 1.0 / vt)
    vR = _scale(vt, _inflow(cz, mu2, muz, prm[FLOOR], int(prm[ITER])))
    diff = _sub(vR, wr)
    sg = 1.0 if diff[0] > 0 else (-1.0 if diff[0] < 0 else 0.0)
    through = _scale(sg, diff) if abs(diff[0]) >= THROUGH_MIN else _const(THROUGH_MIN)
    vf = _sqrt(_add(_sub(_mul(V, V), _mul(wr, wr)), _mul(through, through)))
    kp = _div(V, through)
    flags = 0
    if alpha[0] < box[0] or alpha[0] > box[1]:
        flags |= 1
    if kp[0] < box[2] or kp[0] > box[3]:
        flags |= 2
    if gamma[0] < box[4] or gamma[0] > box[5]:
        flags |= 4
    _net(alpha, kp, shr[0], shr[1], shr[2], shr[3], shr[4], shr[5], h1, h2, nn)
    sx, sy = _rot(_dual(nn, 0), _dual(nn, 1), cb, sb)
    sz = _dual(nn, 2)
    fac = _div(_const(prm[DIAM] / 2), vf)
    rp, rq, rr = _scale(p, fac), _scale(q, fac), _scale(r, fac)
    sx = _add(
        sx, _add(_add(_scale(srate[0, 0], rp), _scale(srate[1, 0], rq)), _scale(srate[2, 0], rr))
    )
    sy = _add(
        sy, _add(_add(_scale(srate[0, 1], rp), _scale(srate[1, 1], rq)), _scale(srate[2, 1], rr))
    )
    sz = _add(
        sz, _add(_add(_scale(srate[0, 2], rp), _scale(srate[1, 2], rq)), _scale(srate[2, 2], rr))
    )
    qs = _scale(prm[AREA], _mul(_scale(0.5 * prm[RHO], vf), vf))
    fs, mass = prm[FS], prm[MASS]
    for i in range(3):
        ci, si = (cx, sx) if i == 0 else ((cy, sy) if i == 1 else (cz, sz))
        gi = _add(_scale(-fs, ci), _mul(qs, si))
        res[i] = gi[0] / mass
        for j in range(3):  # dv_r/dw = -R_bi: J_ij = -sum_k dg_i/dv_k R[j][k]
            res[3 + 3 * i + j] = -(gi[1] * R[j][0] + gi[2] * R[j][1] + gi[3] * R[j][2]) / mass
    return flags


@_jit
def _count(flags, counts):
    counts[0] += flags & 1
    counts[1] += (flags >> 1) & 1
    counts[2] += (flags >> 2) & 1


@_jit
def _inverse_metric(J, r_inv, P):
    """P = K0^-1, K0 = r_inv J^T J (3 x 3): the gauss_newton metric at zero wind."""
    K = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            K[i, j] = r_inv * (J[0, i] * J[0, j] + J[1, i] * J[1, j] + J[2, i] * J[2, j])
    c00 = K[1, 1] * K[2, 2] - K[1, 2] * K[2, 1]
    c01 = K[1, 2] * K[2, 0] - K[1, 0] * K[2, 2]
    c02 = K[1, 0] * K[2, 1] - K[1, 1] * K[2, 0]
    det = K[0, 0] * c00 + K[0, 1] * c01 + K[0, 2] * c02
    P[0, 0], P[1, 0], P[2, 0] = c00 / det, c01 / det, c02 / det
    P[0, 1] = (K[0, 2] * K[2, 1] - K[0, 1] * K[2, 2]) / det
    P[1, 1] = (K[0, 0] * K[2, 2] - K[0, 2] * K[2, 0]) / det
    P[2, 1] = (K[0, 1] * K[2, 0] - K[0, 0] * K[2, 1]) / det
    P[0, 2] = (K[0, 1] * K[1, 2] - K[0, 2] * K[1, 1]) / det
    P[1, 2] = (K[0, 2] * K[1, 0] - K[0, 0] * K[1, 2]) / det
    P[2, 2] = (K[0, 0] * K[1, 1] - K[0, 1] * K[1, 0]) / det


def _work(m: int, LH: int):
    """Scratch of `_sample`: duals (16, 4), hidden layers (3, L H) x 2, features (4 m + 28, 4)."""
    return (np.zeros((16, 4)), np.zeros((3, LH)), np.zeros((3, LH)), np.zeros((4 * m + 28, 4)))


@_jit
def _jacobians(x, u, w, tables, work, g, J, counts):
    """g (M, 3) and J (M, 3, 3) at M samples (x (M, 12), u (M, 4), w (M, 3))."""
    prm, knots, inner, C3, W, rot, shr, srate, box = tables
    res = np.empty(12)
    for i in range(x.shape[0]):
        _count(
            _sample(x[i], u[i], w[i], prm, knots, inner, C3, W, rot, shr, srate, box, work, res),
            counts,
        )
        for k in range(3):
            g[i, k] = res[k]
            for j in range(3):
                J[i, k, j] = res[3 + 3 * k + j]


@_jit
def _preconditioner(x, u, r_inv, tables, work, P, counts):
    """K0^-1 (N, 3, 3) of one flight (x (N, 12), u (N, 4)): J at zero wind, `_inverse_metric`."""
    prm, knots, inner, C3, W, rot, shr, srate, box = tables
    res = np.empty(12)
    w0 = np.zeros(3)
    J = np.empty((3, 3))
    for n in range(x.shape[0]):
        _count(
            _sample(x[n], u[n], w0, prm, knots, inner, C3, W, rot, shr, srate, box, work, res),
            counts,
        )
        for k in range(3):
            for j in range(3):
                J[k, j] = res[3 + 3 * k + j]
        _inverse_metric(J, r_inv, P[n])


@_jit
def _vt_sequential(x, u, z, valid, P_shared, metric, coef, tables, work, out, resid, counts):
    """The VT's sequential recursion (`VariationalEstimator._sequential`), flight by flight:
    w (B, N, 3) entering each sample into `out`, the residual z - g into `resid`.  coef =
    (rho, beta, dt, a_max, kappa, r_inv); metric 1 (gauss_newton): the forcing kappa K0^-1 G
    with K0^-1 from P_shared (1, N, 3, 3) when given (flights sharing one state), else
    computed per flight; metric 0 (gradient): G = J^T R^-1 r."""
    prm, knots, inner, C3, W, rot, shr, srate, box = tables
    rho, beta, dt, a_max, kappa, r_inv = coef
    B, N = valid.shape
    res = np.empty(12)
    P = np.empty((N, 3, 3))
    for b in range(B):
        if metric == 1:
            if P_shared.shape[0] > 0:
                P[:] = P_shared[0]
            else:
                _preconditioner(x[b], u[b], r_inv, tables, work, P, counts)
        l0, l1, l2 = 0.0, 0.0, 0.0
        w = np.zeros(3)
        for n in range(N):
            out[b, n, 0], out[b, n, 1], out[b, n, 2] = w[0], w[1], w[2]
            _count(
                _sample(
                    x[b, n], u[b, n], w, prm, knots, inner, C3, W, rot, shr, srate, box, work, res
                ),
                counts,
            )
            r0, r1, r2 = z[b, n, 0] - res[0], z[b, n, 1] - res[1], z[b, n, 2] - res[2]
            resid[b, n, 0], resid[b, n, 1], resid[b, n, 2] = r0, r1, r2
            r0, r1, r2 = r_inv * r0, r_inv * r1, r_inv * r2
            G0 = r0 * res[3] + r1 * res[6] + r2 * res[9]
            G1 = r0 * res[4] + r1 * res[7] + r2 * res[10]
            G2 = r0 * res[5] + r1 * res[8] + r2 * res[11]
            if metric == 1:
                Pn = P[n]
                G0, G1, G2 = (
                    kappa * (Pn[0, 0] * G0 + Pn[0, 1] * G1 + Pn[0, 2] * G2),
                    kappa * (Pn[1, 0] * G0 + Pn[1, 1] * G1 + Pn[1, 2] * G2),
                    kappa * (Pn[2, 0] * G0 + Pn[2, 1] * G1 + Pn[2, 2] * G2),
                )
            if valid[b, n]:
                l0, l1, l2 = rho * l0 + beta * G0, rho * l1 + beta * G1, rho * l2 + beta * G2
                norm = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
                if norm > 0:
                    k = a_max * math.tanh(norm) / norm
                    w[0], w[1], w[2] = (
                        w[0] + dt * (k * l0),
                        w[1] + dt * (k * l1),
                        w[2] + dt * (k * l2),
                    )


def add_counts(envelope, evaluations: int, counts) -> None:
    """Add a kernel run's evaluations and outside-box counts (alpha, k, gamma) to the network
    model's `EnvelopeCounter` (None: not tracked)."""
    if envelope is None:
        return
    envelope.total += int(evaluations)
    for name, c in zip(("alpha", "k", "gamma"), counts, strict=True):
        envelope.outside[name] += int(c)


class NetworkKernel:
    """The compiled force path of one network vehicle model (see module doc): its folded
    networks, schedule plan and scalars as arrays."""

    def __init__(self, model):
        from ..estimation.nn_model import FORCE_OUTPUTS

        loads = model.loads
        P, rp, sched = model.params, model.params.rotor, loads.schedule
        coefs = getattr(loads.coefs, "_coefs", loads.coefs)  # Float32Networks: the set itself
        C3, W = sched._plan(tuple(FORCE_OUTPUTS))
        sp = sched.offsets.spline
        prm = np.zeros(N_PRM)
        prm[[MASS, RHO, AREA, DIAM, FS, VT, OMEGA, FLOOR, ITER]] = (
            P.mass, P.rho, P.area, P.diameter, loads.fs, rp.tip_speed, rp.omega,
            rp.vrs_min_inflow, rp.newton_iterations,
        )  # fmt: skip
        prm[[TURNED, V_LO, V_HI, M_POW]] = (
            sched.sideslip == "wind_frame",
            sp.lo,
            sp.hi,
            sched.offsets.m,
        )
        nets = [_net_arrays(coefs._fused(g, tuple(FORCE_OUTPUTS))) for g in ("rotor", "shroud")]
        box = np.array([v for k in ("alpha", "k", "gamma") for v in coefs.box[k]], dtype=float)
        srate = np.ascontiguousarray(loads.shr_rate.numpy()[:, :3])
        self.tables = (
            prm, sp.knots.numpy().copy(), sp.inner.numpy().copy(), C3.numpy().copy(),
            np.ascontiguousarray(W.numpy().transpose(0, 2, 1)), nets[0], nets[1], srate, box,
        )  # fmt: skip
        self._work = (int(sched.offsets.m), max(n[0].shape[1] for n in nets))

    @classmethod
    def for_model(cls, model):
        """The kernel of `model`, or None where it is not a network model the kernel
        reproduces (other loads, networks that are not two-hidden-layer tanh) or numba is
        missing.  Memoised on the load model."""
        from ..estimation.nn_model import FORCE_OUTPUTS, NetworkLoads
        from ..surrogate.schedule import OperatingSchedule

        loads = getattr(model, "loads", None)
        if numba is None or not isinstance(loads, NetworkLoads):
            return None
        if not isinstance(loads.schedule, OperatingSchedule):
            return None
        coefs = getattr(loads.coefs, "_coefs", loads.coefs)
        fused = getattr(coefs, "_fused", None)
        if fused is None or any(
            fused(g, tuple(FORCE_OUTPUTS)) is None for g in ("rotor", "shroud")
        ):
            return None
        if getattr(loads, "_kernel", None) is None:
            loads._kernel = cls(model)
        return loads._kernel

    def work(self):
        return _work(*self._work)

    def jacobian(self, x, u, w):
        """(g (M, 3) [m/s^2], J = dg/dw (M, 3, 3) [1/s], outside-box counts (alpha, k, gamma))
        at M samples of state x (M, 12), controls u (M, 4), NED wind w (M, 3) (numpy)."""
        x, u, w = (np.ascontiguousarray(a, dtype=float).reshape(-1, a.shape[-1]) for a in (x, u, w))
        g, J, counts = np.empty((len(x), 3)), np.empty((len(x), 3, 3)), np.zeros(3, dtype=np.int64)
        _jacobians(x, u, w, self.tables, self.work(), g, J, counts)
        return g, J, counts

    def preconditioner(self, x, u, r_inv: float):
        """K0^-1 (N, 3, 3) of one flight (x (N, 12), u (N, 4)) and the outside-box counts."""
        x, u = (np.ascontiguousarray(a, dtype=float) for a in (x, u))
        P, counts = np.empty((len(x), 3, 3)), np.zeros(3, dtype=np.int64)
        _preconditioner(x, u, float(r_inv), self.tables, self.work(), P, counts)
        return P, counts

    def sequential(self, x, u, z, valid, P_shared, gauss_newton: bool, coef):
        """The VT's sequential recursion over (B, N) flights (numpy inputs; `_vt_sequential`):
        (w entering each sample (B, N, 3), residual z - g (B, N, 3), outside-box counts)."""
        x, u, z = (np.ascontiguousarray(a, dtype=float) for a in (x, u, z))
        B, N = valid.shape
        out, resid = np.empty((B, N, 3)), np.empty((B, N, 3))
        counts = np.zeros(3, dtype=np.int64)
        P = np.zeros((0, N, 3, 3)) if P_shared is None else np.ascontiguousarray(P_shared[None])
        coef = tuple(float(c) for c in coef)
        _vt_sequential(
            x, u, z, np.ascontiguousarray(valid, dtype=np.bool_), P, int(gauss_newton), coef,
            self.tables, self.work(), out, resid, counts,
        )  # fmt: skip
        return out, resid, counts


def _net_arrays(fused):
    """`export._fused` (L, H, w0, b0, w1, b1, w2, c) as the kernel's arrays: w0 (2, L H), b0
    (L H,), layer 2 transposed (L, H out, H in) (the blocks of a block-diagonal layer), b1
    (L, H), w2 (L, H, 3), c (3,): the three force columns."""
    L, H, w0, b0, w1, b1, w2, c = (t.numpy() if isinstance(t, torch.Tensor) else t for t in fused)
    if w1.ndim == 2:
        w1 = np.stack([w1[i * H : (i + 1) * H, i * H : (i + 1) * H] for i in range(L)])
    return (
        np.ascontiguousarray(w0, dtype=float),
        np.ascontiguousarray(b0, dtype=float).reshape(L * H),
        np.ascontiguousarray(w1.transpose(0, 2, 1), dtype=float),  # (L, out, in)
        np.ascontiguousarray(b1, dtype=float).reshape(L, H),
        np.ascontiguousarray(w2[:, :3], dtype=float).reshape(L, H, 3),
        np.ascontiguousarray(c[:3], dtype=float),
    )
