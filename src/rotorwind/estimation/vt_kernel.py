"""The network accelerometer model g_NN and its wind Jacobian, compiled (numba), for both VT
solvers (issue 14).

The torch model (`nn_model.NetworkLoads` through `VehicleModel.specific_force`) costs ~435
tensor operations forward and reverse per call: at 1000 flights a call is still mostly
per-operation overhead (~12 us a flight-sample), and at large batches its arithmetic is
memory-bound (~5 us).  This module evaluates the same function in compiled loops: g at
(x, u, w) and J = dg/dw in forward mode, each intermediate a dual number (value, d/du_r,
d/dv_r, d/dw_r) in the air-relative velocity, then J = -(dg/dv_r) R_bi.  The per-sample
physics runs sample by sample around the two network groups, which run layer by layer over
the whole batch (BLAS for layer 2, one reverse pass per network for its d/d(inputs)).  It
is a second implementation of the network model's force path, held to it by
`tests/test_vt_kernel.py` (g and J against autograd, the batched VT against the torch
sequential solver), and used only where it is that model: network loads with folded
two-hidden-layer networks and the operating-point schedule (`NetworkKernel.for_model` returns
None otherwise, and the VT keeps the torch path).

Inflow: the fixed Newton iterations and bisection fallback of `rotor.solve_inflow`, and the
derivative of its last step from the converged point (what autograd differentiates there).
"""

from __future__ import annotations

import math
import threading

import numpy as np

try:
    import numba
except ImportError:  # the VT falls back to the torch model (`kernel: auto`)
    numba = None

# The torch model's own constants, copied (importing vehicle/ would import torch, which
# `warm_up` avoids); tests/test_vt_kernel.py holds each to its original.
EPS = 1e-6  # aero._EPS: the regularisation of |v_h| [m/s]
INFLOW_TOL = 1e-13  # rotor._INFLOW_TOL
THROUGH_MIN = 1e-3  # aero.velocity_parameter's floor on |v_R - w_r| [m/s]
BISECT_STEPS = 80  # rotor._bisect's iterations
# prm: the model's scalars, by index
MASS, RHO, AREA, DIAM, FS, VT, OMEGA, FLOOR, ITER, TURNED, V_LO, V_HI, M_POW = range(13)
N_PRM = 13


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


# tanh in vectorisable arithmetic (libm's costs ~60 ns a call here, 160 calls a sample), from
# Cephes' exp: 2|x| = n ln 2 + g, |g| <= ln 2 / 2, exp(g) = (Q + p) / (Q - p) (its Pade form),
# so with s = 2^n (an integer shift; |x| <= 21, where tanh is 1 to double precision)
#   tanh|x| = expm1(2|x|) / (expm1(2|x|) + 2) = ((s - 1) Q + (s + 1) p) / ((s + 1) Q + (s - 1) p),
# one division and no cancellation near 0 (s - 1 = 0 exactly there: p / Q, the Pade form of
# tanh(g / 2)), so no second rational for small |x| as in Cephes' tanh (that, both forms and a
# select: 5.1-6.0 ns an element, this 3.8-4.6).  Measured against numpy.tanh on 260,000 points
# in [-30, 30] (20,000 of them log-spaced in [1e-12, 1]): 4.8e-16 relative.
_EP = (1.26177193074810590878e-4, 3.02994407707441961300e-2, 9.99999999999999999910e-1)
_EQ = (3.00198505138664455042e-6, 2.52448340349684104192e-3, 2.27265548208155028766e-1, 2.0)
_LN2_HI, _LN2_LO, _LOG2E = 6.93145751953125e-1, 1.42860682030941723212e-6, 1.4426950408889634


@_jit_fast
def tanh_inplace(z):
    """z <- tanh(z) for a 1-D float64 array (see above): a loop that vectorises."""
    e0, e1, e2 = _EP
    f0, f1, f2, f3 = _EQ
    for j in range(z.shape[0]):
        x = z[j]
        a = min(abs(x), 21.0)
        y = 2.0 * a
        n = int(_LOG2E * y + 0.5)
        g = (y - n * _LN2_HI) - n * _LN2_LO
        gg = g * g
        p = g * ((e0 * gg + e1) * gg + e2)
        q = ((f0 * gg + f1) * gg + f2) * gg + f3
        s = float(1 << n)
        r = ((s - 1.0) * q + (s + 1.0) * p) / ((s + 1.0) * q + (s - 1.0) * p)
        z[j] = math.copysign(r, x)


@_jit_fast
def _net_batch(A, Bd, w0, b0, w1, w1t, b1, w2, col, c, H1, H2, G1, out):
    """Folded two-hidden-layer tanh networks (`export._fused`, L of them, network n writing
    column col[n] of the three force columns with weights w2[n]) at M samples of input duals
    A, Bd (M, 4): out (M, 3, 4) the three columns as duals.  Layer by layer over all samples
    (layer 2 as one BLAS product per network), then one reverse pass per network (its single
    output) for d/dA and d/dB, chained to the duals' three directions.  w1 (L, in, out), w1t
    its transpose; H1, H2, G1 (L, M, H) scratch."""
    L, H = w1.shape[0], w1.shape[1]
    M = A.shape[0]
    for m in range(M):
        for k in range(3):
            out[m, k, 0], out[m, k, 1], out[m, k, 2], out[m, k, 3] = c[k], 0.0, 0.0, 0.0
    for n in range(L):
        h1, h2, g1 = H1[n], H2[n], G1[n]
        base = n * H
        for m in range(M):
            a0, b0_ = A[m, 0], Bd[m, 0]
            for o in range(H):
                h1[m, o] = a0 * w0[0, base + o] + b0_ * w0[1, base + o] + b0[base + o]
        tanh_inplace(h1.reshape(M * H))
        np.dot(h1, w1[n], h2)
        for m in range(M):
            for o in range(H):
                h2[m, o] += b1[n, o]
        tanh_inplace(h2.reshape(M * H))
        k = col[n]
        for m in range(M):  # the value; then the output's gradient at layer 2's input
            y = 0.0
            for o in range(H):
                t = h2[m, o]
                y += t * w2[n, o]
                h2[m, o] = w2[n, o] * (1.0 - t * t)
            out[m, k, 0] += y
        np.dot(h2, w1t[n], g1)  # back through layer 2
        for m in range(M):
            da, db = 0.0, 0.0
            for i in range(H):
                t = h1[m, i]
                gi = g1[m, i] * (1.0 - t * t)
                da += gi * w0[0, base + i]
                db += gi * w0[1, base + i]
            for e in range(1, 4):
                out[m, k, e] += da * A[m, e] + db * Bd[m, e]


@_jit_fast
def _terms(V, alpha, xs, prm, knots, inner, C3, Wt, f, out):
    """`OperatingSchedule.terms` for the rows (0, 1, 2): out[0:3] the flow-part offset a,
    out[3:6] the body-fixed rest b (not yet turned), duals; xs (7, 4) the inputs as duals,
    Wt the plan's W transposed (n - 1, 6, F); f (F, 4) scratch.  (Measured slower: skipping
    the zero entries of W, 184 of the 288 for the shipped schedule, by gathers or by each
    row's nonzero range: either stops the vectorised fixed-length sums.)"""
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
    for o in range(6):
        s0, s1, s2, s3 = 0.0, 0.0, 0.0, 0.0
        for col in range(4 * m + 28):
            wv = Wt[k, o, col]
            s0 += f[col, 0] * wv
            s1 += f[col, 1] * wv
            s2 += f[col, 2] * wv
            s3 += f[col, 3] * wv
        out[o, 0], out[o, 1], out[o, 2], out[o, 3] = s0, s1, s2, s3


@_jit
def _residual(li, c0, mu2, muz, floor):
    """(F, d, d_raw, lam) of `rotor.solve_inflow`'s residual (c1 = 0), values only."""
    lam = li - muz
    d_raw = math.sqrt(mu2 + lam * lam)
    d = max(d_raw, floor)
    return 2 * li * d - c0, d, d_raw, lam


@_jit
def _newton_step(li, c0, mu2, muz, floor):
    """One step of `rotor.solve_inflow` (c1 = 0), values only."""
    F, d, d_raw, lam = _residual(li, c0, mu2, muz, floor)
    act = 1.0 if d_raw > floor else 0.0
    return li - F / (2 * d + 2 * li * lam / d * act)


@_jit
def _inflow_start(c0, muz):
    """`rotor.solve_inflow`'s starting lambda_i (values)."""
    sg = c0 + 1e-12
    li = math.sqrt(abs(c0) / 2 + 1e-6) * (1.0 if sg > 0 else (-1.0 if sg < 0 else 0.0))
    return li + max(muz, 0.0)


@_jit
def _inflow_fallback(li, c0, mu2, muz, floor):
    """`rotor.solve_inflow`'s bisection where its Newton iterations left a residual (values)."""
    if abs(_residual(li, c0, mu2, muz, floor)[0]) > INFLOW_TOL * (1 + abs(c0)):
        h = c0 / (2 * floor)
        lo, hi = min(h, 0.0), max(h, 0.0)
        for _ in range(BISECT_STEPS):
            mid = (lo + hi) / 2
            if _residual(mid, c0, mu2, muz, floor)[0] < 0:
                lo = mid
            else:
                hi = mid
        li = (lo + hi) / 2
    return li


@_jit
def _inflow_last(li, c0, mu2, muz, floor):
    """lambda_i as a dual: `rotor.solve_inflow`'s differentiable last step from the converged
    li (a constant), thrust coefficient c0 (c1 = 0)."""
    L = _const(li)
    lam = _sub(L, muz)
    d_raw = _sqrt(_add(mu2, _mul(lam, lam)))
    d = d_raw if d_raw[0] >= floor else _const(floor)
    F = _sub(_scale(2 * li, d), c0)
    act = 1.0 if d_raw[0] > floor else 0.0
    Dn = _add(_scale(2.0, d), _scale(act, _div(_scale(2 * li, lam), d)))
    return _sub(L, _div(F, Dn))


# slots of a sample's duals in S (M, NS, 4): airspeed, alpha, cos/sin beta_h, gamma, the
# schedule's flow-part offsets a (3) and body-fixed terms b (3, turned), the rotor
# coefficients (3), V_f, the shroud's k
S_V, S_AL, S_CB, S_SB, S_GA, S_A, S_B, S_C, S_VF, S_KP = 0, 1, 2, 3, 4, 5, 8, 11, 14, 15
NS = 16


@_jit
def _dual(a, i):
    return (a[i, 0], a[i, 1], a[i, 2], a[i, 3])


@_jit
def _put(S, i, d):
    S[i, 0], S[i, 1], S[i, 2], S[i, 3] = d[0], d[1], d[2], d[3]


@_jit
def _front(x, u, w, prm, knots, inner, C3, Wt, tmp, f, S, Rv, seed):
    """One sample up to the rotor networks: the frame (R_ib and (u_r, v_r, w_r) into Rv), the
    flow angles and the schedule's terms (duals into S).  The torch model's arithmetic
    (`NetworkLoads.__call__`, forces only), each line on duals.  The duals' directions are
    (u_r, v_r, w_r) (seed 0) or the rates (p, q, r) (seed 1: `NetworkKernel.jacobian`'s
    dg/d(p, q, r), `accel_linearise`)."""
    cf, sf = math.cos(x[3]), math.sin(x[3])
    ct, st = math.cos(x[4]), math.sin(x[4])
    cp, sp = math.cos(x[5]), math.sin(x[5])
    R = (
        (ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp),
        (ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp),
        (-st, sf * ct, cf * ct),
    )
    for i in range(3):
        for j in range(3):
            Rv[3 * i + j] = R[i][j]
    v0 = 1.0 if seed == 0 else 0.0
    ur = (x[0] - (R[0][0] * w[0] + R[1][0] * w[1] + R[2][0] * w[2]), v0, 0.0, 0.0)
    vr = (x[1] - (R[0][1] * w[0] + R[1][1] * w[1] + R[2][1] * w[2]), 0.0, v0, 0.0)
    wr = (x[2] - (R[0][2] * w[0] + R[1][2] * w[1] + R[2][2] * w[2]), 0.0, 0.0, v0)
    Rv[9], Rv[10], Rv[11] = ur[0], vr[0], wr[0]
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
    _put(S, S_V, V)
    _put(S, S_AL, alpha)
    _put(S, S_CB, cb)
    _put(S, S_SB, sb)
    _put(S, S_GA, (V[0] / vt, V[1] / vt, V[2] / vt, V[3] / vt))
    # schedule inputs ((p, q, r)/Omega, controls), turned into the in-plane wind frame
    om = prm[OMEGA]
    xi = (x[6] / om, x[7] / om, x[8] / om, u[0], u[1], u[2], u[3])
    for j in range(7):
        tmp[j, 0], tmp[j, 1], tmp[j, 2], tmp[j, 3] = xi[j], 0.0, 0.0, 0.0
    if seed == 1:
        for j in range(3):
            tmp[j, 1 + j] = 1.0 / om
    turned = prm[TURNED] > 0.5
    c, s = _const(1.0), _const(0.0)
    if turned:  # schedule._direction: (1, 0) where the horizontal flow is ~0
        none = 1.0 if cb[0] * cb[0] + sb[0] * sb[0] < 0.5 else 0.0
        c = _add(_scale(1.0 - none, cb), _const(none))
        s = _scale(1.0 - none, sb)
        for i in (0, 3):
            a_, b_ = _dual(tmp, i), _dual(tmp, i + 1)
            xa = _add(_mul(c, a_), _mul(s, b_))
            xb = _sub(_mul(c, b_), _mul(s, a_))
            for e in range(4):
                tmp[i, e], tmp[i + 1, e] = xa[e], xb[e]
    ab = S[S_A : S_A + 6]
    _terms(V, alpha, tmp[0:7], prm, knots, inner, C3, Wt, f, ab)
    if turned:
        b0, b1 = _rot(_dual(ab, 3), _dual(ab, 4), c, s)
        _put(S, S_B, b0)
        _put(S, S_B + 1, b1)


@_jit
def _rotor_coefs(S, nn):
    """One sample's rotor force coefficients (duals into S) from the rotor networks' columns
    nn (3, 4) and the schedule's terms."""
    cb, sb = _dual(S, S_CB), _dual(S, S_SB)
    fx = _add(_dual(nn, 0), _dual(S, S_A))
    fy = _add(_dual(nn, 1), _dual(S, S_A + 1))
    fz = _add(_dual(nn, 2), _dual(S, S_A + 2))
    bx, by = _rot(fx, fy, cb, sb)
    cz = _add(fz, _dual(S, S_B + 2))
    _put(S, S_C, _add(bx, _dual(S, S_B)))
    _put(S, S_C + 1, _add(by, _dual(S, S_B + 1)))
    _put(S, S_C + 2, cz)


@_jit
def _middle(prm, box, S, Rv, li, seed):
    """One sample from its converged inflow li (a value) to the shroud networks' inputs: the
    inflow as a dual, V_f and k (duals into S); the out-of-box flags (1 alpha, 2 k, 4
    gamma)."""
    V = _dual(S, S_V)
    cz = _dual(S, S_C + 2)
    v0 = 1.0 if seed == 0 else 0.0
    ur, vr, wr = (Rv[9], v0, 0.0, 0.0), (Rv[10], 0.0, v0, 0.0), (Rv[11], 0.0, 0.0, v0)
    vt = prm[VT]
    mu2 = _add(_mul(ur, ur), _mul(vr, vr))
    vt2 = vt * vt
    mu2 = (mu2[0] / vt2, mu2[1] / vt2, mu2[2] / vt2, mu2[3] / vt2)
    muz = (wr[0] / vt, 0.0, 0.0, v0 / vt)
    vR = _scale(vt, _inflow_last(li, cz, mu2, muz, prm[FLOOR]))
    diff = _sub(vR, wr)
    sg = 1.0 if diff[0] > 0 else (-1.0 if diff[0] < 0 else 0.0)
    through = _scale(sg, diff) if abs(diff[0]) >= THROUGH_MIN else _const(THROUGH_MIN)
    vf = _sqrt(_add(_sub(_mul(V, V), _mul(wr, wr)), _mul(through, through)))
    kp = _div(V, through)
    _put(S, S_VF, vf)
    _put(S, S_KP, kp)
    alpha, gamma = S[S_AL, 0], S[S_GA, 0]
    flags = 0
    if alpha < box[0] or alpha > box[1]:
        flags |= 1
    if kp[0] < box[2] or kp[0] > box[3]:
        flags |= 2
    if gamma < box[4] or gamma > box[5]:
        flags |= 4
    return flags


@_jit
def _back(x, prm, srate, S, Rv, nn, res, seed):
    """One sample from the shroud networks' columns nn (3, 4): g (res[0:3]) and J = dg/dw
    (res[3:12], row-major); with seed 1, dg/d(p, q, r) in J's place."""
    cb, sb, vf = _dual(S, S_CB), _dual(S, S_SB), _dual(S, S_VF)
    sx, sy = _rot(_dual(nn, 0), _dual(nn, 1), cb, sb)
    sz = _dual(nn, 2)
    fac = _div(_const(prm[DIAM] / 2), vf)
    rp, rq, rr = _scale(x[6], fac), _scale(x[7], fac), _scale(x[8], fac)
    if seed == 1:  # d(rate * fac)/d rate = fac
        rp, rq, rr = (
            (rp[0], rp[1] + fac[0], rp[2], rp[3]),
            (rq[0], rq[1], rq[2] + fac[0], rq[3]),
            (rr[0], rr[1], rr[2], rr[3] + fac[0]),
        )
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
        si = sx if i == 0 else (sy if i == 1 else sz)
        gi = _add(_scale(-fs, _dual(S, S_C + i)), _mul(qs, si))
        res[i] = gi[0] / mass
        if seed == 1:
            for j in range(3):
                res[3 + 3 * i + j] = gi[1 + j] / mass
            continue
        for j in range(3):  # dv_r/dw = -R_bi: J_ij = -sum_k dg_i/dv_k R[j][k]
            res[3 + 3 * i + j] = (
                -(gi[1] * Rv[3 * j] + gi[2] * Rv[3 * j + 1] + gi[3] * Rv[3 * j + 2]) / mass
            )


@_jit
def _count(flags, counts):
    counts[0] += flags & 1
    counts[1] += (flags >> 1) & 1
    counts[2] += (flags >> 2) & 1


@_jit
def _eval(x, u, w, tables, work, res, counts, seed=0):
    """g and J (res (M, 12)) at M samples (x (M, 12), u (M, 4), w (M, 3)); out-of-box counts
    added to counts.  The per-sample phases around the two batched network evaluations.
    seed 1: dg/d(p, q, r) in J's place (`_front`)."""
    prm, knots, inner, C3, Wt, rot, shr, srate, box = tables
    tmp, f, S, Rv, NA, NB, NN, H1, H2, G1 = work
    M = x.shape[0]
    for m in range(M):
        _front(x[m], u[m], w[m], prm, knots, inner, C3, Wt, tmp, f, S[m], Rv[m], seed)
        for e in range(4):
            NA[m, e], NB[m, e] = S[m, S_AL, e], S[m, S_GA, e]
    _net_batch(NA, NB, *rot, H1, H2, G1, NN)
    # the inflow's values by rows (c0, mu^2, mu_z, lambda_i) over all samples: the Newton
    # iterations innermost over the samples vectorise (one sample's are a chain of
    # dependent divisions and square roots: 0.4 us a sample of 3.7)
    LI = np.empty((4, M))
    vt, floor, iters = prm[VT], prm[FLOOR], int(prm[ITER])
    vt2 = vt * vt
    for m in range(M):
        _rotor_coefs(S[m], NN[m])
        LI[0, m] = S[m, S_C + 2, 0]
        LI[1, m] = (Rv[m, 9] * Rv[m, 9] + Rv[m, 10] * Rv[m, 10]) / vt2
        LI[2, m] = Rv[m, 11] / vt
    for m in range(M):
        LI[3, m] = _inflow_start(LI[0, m], LI[2, m])
    for _ in range(iters):
        for m in range(M):
            LI[3, m] = _newton_step(LI[3, m], LI[0, m], LI[1, m], LI[2, m], floor)
    for m in range(M):
        li = _inflow_fallback(LI[3, m], LI[0, m], LI[1, m], LI[2, m], floor)
        _count(_middle(prm, box, S[m], Rv[m], li, seed), counts)
        for e in range(4):
            NB[m, e] = S[m, S_KP, e]
    _net_batch(NA, NB, *shr, H1, H2, G1, NN)
    for m in range(M):
        _back(x[m], prm, srate, S[m], Rv[m], NN[m], res[m], seed)


@_jit
def _inverse_metric(J, r_inv, P):
    """P = K0^-1, K0 = r_inv J^T J (3 x 3, J row-major in J[0:9]): the gauss_newton metric,
    by its adjugate (K0 symmetric; on scalars: this runs for every flight at every step)."""
    k00 = r_inv * (J[0] * J[0] + J[3] * J[3] + J[6] * J[6])
    k01 = r_inv * (J[0] * J[1] + J[3] * J[4] + J[6] * J[7])
    k02 = r_inv * (J[0] * J[2] + J[3] * J[5] + J[6] * J[8])
    k11 = r_inv * (J[1] * J[1] + J[4] * J[4] + J[7] * J[7])
    k12 = r_inv * (J[1] * J[2] + J[4] * J[5] + J[7] * J[8])
    k22 = r_inv * (J[2] * J[2] + J[5] * J[5] + J[8] * J[8])
    c00, c01, c02 = k11 * k22 - k12 * k12, k12 * k02 - k01 * k22, k01 * k12 - k11 * k02
    det = k00 * c00 + k01 * c01 + k02 * c02
    P[0, 0], P[0, 1], P[0, 2] = c00 / det, c01 / det, c02 / det
    P[1, 0], P[2, 0] = P[0, 1], P[0, 2]
    P[1, 1] = (k00 * k22 - k02 * k02) / det
    P[1, 2] = (k02 * k01 - k00 * k12) / det
    P[2, 1] = P[1, 2]
    P[2, 2] = (k00 * k11 - k01 * k01) / det


@_jit
def _preconditioner(x, u, r_inv, tables, work, P, counts):
    """K0^-1 (N, 3, 3) at N samples (x (N, 12), u (N, 4)): J at zero wind, `_inverse_metric`."""
    res = np.empty((x.shape[0], 12))
    _eval(x, u, np.zeros((x.shape[0], 3)), tables, work, res, counts)
    for n in range(x.shape[0]):
        _inverse_metric(res[n, 3:], r_inv, P[n])


@_jit
def _rows(a, buf):
    """A step's (B, m) inputs: a itself, or its one row (flights sharing one state) copied
    into buf (B, m)."""
    if a.shape[0] == buf.shape[0]:
        return a
    for b in range(buf.shape[0]):
        for j in range(buf.shape[1]):
            buf[b, j] = a[0, j]
    return buf


@_jit
def _vt_sequential(x, u, z, valid, P_shared, metric, coef, tables, work, out, rnorm, counts):
    """The VT's sequential recursion (`VariationalEstimator._sequential`) over B flights, step
    by step (time-major arrays: x (N, B, 12), u (N, B, 4), z (N, B, 3), valid (N, B); x and u
    (N, 1, m) where all flights share them): w entering each sample into out (N, B, 3), the
    residual's norm |z - g| into rnorm (N, B).  coef = (rho, beta, dt, a_max, kappa, r_inv);
    metric 1 (gauss_newton): the forcing kappa K0^-1 G with K0^-1 from P_shared (1, N, 3, 3)
    when given (flights sharing one state), else from each flight's J at zero wind; metric 0
    (gradient): G = J^T R^-1 r."""
    rho, beta, dt, a_max, kappa, r_inv = coef
    N, B = valid.shape
    lam, w, w0 = np.zeros((B, 3)), np.zeros((B, 3)), np.zeros((B, 3))
    res, res0 = np.empty((B, 12)), np.empty((B, 12))
    xb, ub = np.empty((B, 12)), np.empty((B, 4))
    P = np.empty((3, 3))
    shared = P_shared.shape[0] > 0
    for n in range(N):
        out[n] = w
        xn, un = _rows(x[n], xb), _rows(u[n], ub)
        _eval(xn, un, w, tables, work, res, counts)
        if metric == 1 and not shared:
            _eval(xn, un, w0, tables, work, res0, counts)
        for b in range(B):
            rb = res[b]
            r0, r1, r2 = z[n, b, 0] - rb[0], z[n, b, 1] - rb[1], z[n, b, 2] - rb[2]
            rnorm[n, b] = math.sqrt(r0 * r0 + r1 * r1 + r2 * r2)
            r0, r1, r2 = r_inv * r0, r_inv * r1, r_inv * r2
            G0 = r0 * rb[3] + r1 * rb[6] + r2 * rb[9]
            G1 = r0 * rb[4] + r1 * rb[7] + r2 * rb[10]
            G2 = r0 * rb[5] + r1 * rb[8] + r2 * rb[11]
            if metric == 1:
                if shared:
                    Pn = P_shared[0, n]
                else:
                    _inverse_metric(res0[b, 3:], r_inv, P)
                    Pn = P
                G0, G1, G2 = (
                    kappa * (Pn[0, 0] * G0 + Pn[0, 1] * G1 + Pn[0, 2] * G2),
                    kappa * (Pn[1, 0] * G0 + Pn[1, 1] * G1 + Pn[1, 2] * G2),
                    kappa * (Pn[2, 0] * G0 + Pn[2, 1] * G1 + Pn[2, 2] * G2),
                )
            if valid[n, b]:
                l0 = rho * lam[b, 0] + beta * G0
                l1 = rho * lam[b, 1] + beta * G1
                l2 = rho * lam[b, 2] + beta * G2
                lam[b, 0], lam[b, 1], lam[b, 2] = l0, l1, l2
                norm = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
                if norm > 0:
                    k = a_max * math.tanh(norm) / norm
                    w[b, 0] = w[b, 0] + dt * (k * l0)
                    w[b, 1] = w[b, 1] + dt * (k * l1)
                    w[b, 2] = w[b, 2] + dt * (k * l2)


@_jit
def recursion_one(c, Bm, ok, lam, w, rho, step, traj, lams, w_end):
    """The VT's co-state and wind recursion over one flight's window (`vt._recursion_one`):
    lam <- rho lam + c_n + B_n w at each valid sample n, then w <- w + step tanh|lam| lam /
    |lam|; w entering each sample into traj (n, 3), lam leaving it into lams, the last w into
    w_end.  c (n, 3), Bm (n, 3, 3) the linearised forcing beta (G + M (w - w_bar)) = c + B w;
    step = dt a_max.  Works without numba too (slowly: then a Python loop)."""
    l0, l1, l2 = lam[0], lam[1], lam[2]
    w0, w1, w2 = w[0], w[1], w[2]
    for n in range(c.shape[0]):
        traj[n, 0], traj[n, 1], traj[n, 2] = w0, w1, w2
        if ok[n]:
            B = Bm[n]
            l0 = rho * l0 + c[n, 0] + B[0, 0] * w0 + B[0, 1] * w1 + B[0, 2] * w2
            l1 = rho * l1 + c[n, 1] + B[1, 0] * w0 + B[1, 1] * w1 + B[1, 2] * w2
            l2 = rho * l2 + c[n, 2] + B[2, 0] * w0 + B[2, 1] * w1 + B[2, 2] * w2
            norm = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
            if norm > 0:
                k = step * math.tanh(norm) / norm
                w0, w1, w2 = w0 + k * l0, w1 + k * l1, w2 + k * l2
        lams[n, 0], lams[n, 1], lams[n, 2] = l0, l1, l2
    w_end[0], w_end[1], w_end[2] = w0, w1, w2


def add_counts(envelope, evaluations: int, counts) -> None:
    """Add a kernel run's evaluations and outside-box counts (alpha, k, gamma) to the network
    model's `EnvelopeCounter` (None: not tracked)."""
    if envelope is None:
        return
    envelope.total += int(evaluations)
    for name, c in zip(("alpha", "k", "gamma"), counts, strict=True):
        envelope.outside[name] += int(c)


# samples a g-and-J call evaluates at a time: the networks' (L, M, H) scratch stays in L2
# (measured on 5000 samples: 3.3-3.5 us a sample in chunks of 1000 against 3.7-3.8 in one)
EVAL_CHUNK = 1024


def model_tables(model, outputs: tuple):
    """The compiled kernels' arrays of a network vehicle model for the coefficient rows
    `outputs` ((0, 1, 2): forces; all six: forces and moments): (tables, (m, L, H)), tables =
    (scalars, the schedule's knots, inner knots, C3 and plan for those rows, both network
    groups' arrays, the shroud rate derivatives (3, r), the training box).  ValueError for a
    layout the kernels are not written for."""
    loads = model.loads
    P, rp, sched = model.params, model.params.rotor, loads.schedule
    coefs = getattr(loads.coefs, "_coefs", loads.coefs)  # Float32Networks: the set itself
    C3, W = sched._plan(tuple(outputs))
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
    r = len(outputs)
    nets = [_net_arrays(coefs._fused(g, tuple(outputs)), r) for g in ("rotor", "shroud")]
    box = np.array([v for k in ("alpha", "k", "gamma") for v in coefs.box[k]], dtype=float)
    srate = np.ascontiguousarray(loads.shr_rate.numpy()[:, :r])
    tables = (
        prm, sp.knots.numpy().copy(), sp.inner.numpy().copy(), C3.numpy().copy(),
        _plan_arrays(W.numpy()), nets[0], nets[1], srate, box,
    )  # fmt: skip
    L = max(n[2].shape[0] for n in nets)
    H = nets[0][2].shape[1]
    if any(n[2].shape[1] != H for n in nets):
        raise ValueError("rotor and shroud networks of different widths")
    return tables, (int(sched.offsets.m), L, H)


def kernel_for(cls, model, attr: str, outputs: tuple):
    """cls(model), memoised on the load model as `attr`, or None where `model` is not a
    network model the compiled kernels reproduce (other loads or schedule, networks that
    are not two-hidden-layer tanh) or numba is missing."""
    from ..estimation.nn_model import NetworkLoads
    from ..surrogate.schedule import OperatingSchedule

    loads = getattr(model, "loads", None)
    if numba is None or not isinstance(loads, NetworkLoads):
        return None
    memo = getattr(loads, attr, None)
    if memo is not None:  # False: looked at, not reproducible
        return memo or None
    if not isinstance(loads.schedule, OperatingSchedule):
        return None
    coefs = getattr(loads.coefs, "_coefs", loads.coefs)
    fused = getattr(coefs, "_fused", None)
    if fused is None or any(fused(g, tuple(outputs)) is None for g in ("rotor", "shroud")):
        return None
    try:
        setattr(loads, attr, cls(model))
    except ValueError:  # a layout the kernel is not written for: the torch path
        setattr(loads, attr, False)
    return getattr(loads, attr) or None


class ScratchCache:
    """A kernel's scratch arrays kept for the next call of the same size, per thread (the
    EKF's window sweeps repeat one call size: allocating and zeroing its ~2 MB at every call
    was ~4 % of the filter's time).  Every kernel writes what it reads of them first, so
    reused scratch gives the same values.  Subclasses build it in `_new_work(M)`."""

    def work(self, M: int):
        local = self.__dict__.get("_scratch") or self.__dict__.setdefault(
            "_scratch", threading.local()
        )
        cache = local.__dict__.setdefault("by_size", {})
        if M not in cache:
            if len(cache) >= 4:  # a few sizes at a time: a window's, its tail's, a chunk's
                cache.clear()
            cache[M] = self._new_work(M)
        return cache[M]


def chunks(M: int, work):
    """(start, stop, scratch) over M samples in chunks of `EVAL_CHUNK`; work(n): the scratch
    of an n-sample chunk (built once for the full chunks)."""
    C = max(1, min(M, EVAL_CHUNK))
    full = work(C)
    for i in range(0, M, C):
        j = min(M, i + C)
        yield i, j, full if j - i == C else work(j - i)


class NetworkKernel(ScratchCache):
    """The compiled force path of one network vehicle model (see module doc): its folded
    networks, schedule plan and scalars as arrays."""

    def __init__(self, model):
        from ..estimation.nn_model import FORCE_OUTPUTS

        self.tables, self._shape = model_tables(model, tuple(FORCE_OUTPUTS))

    @classmethod
    def for_model(cls, model):
        """The kernel of `model`, or None where it is not a network model the kernel
        reproduces (other loads, networks that are not two-hidden-layer tanh) or numba is
        missing.  Memoised on the load model."""
        from ..estimation.nn_model import FORCE_OUTPUTS

        return kernel_for(cls, model, "_kernel", tuple(FORCE_OUTPUTS))

    def _new_work(self, M: int):
        """Scratch of `_eval` for batches of M samples: schedule inputs (7, 4), features
        (4 m + 28, 4), the duals S (M, NS, 4), frame Rv (M, 12), network inputs (M, 4) x 2 and
        outputs (M, 3, 4), hidden layers and gradients (L, M, H) x 3."""
        m, L, H = self._shape
        z = np.zeros
        return (
            z((7, 4)), z((4 * m + 28, 4)), z((M, NS, 4)), z((M, 12)), z((M, 4)), z((M, 4)),
            z((M, 3, 4)), z((L, M, H)), z((L, M, H)), z((L, M, H)),
        )  # fmt: skip

    def jacobian(self, x, u, w, seed: int = 0):
        """(g (M, 3) [m/s^2], J = dg/dw (M, 3, 3) [1/s], outside-box counts (alpha, k, gamma))
        at M samples of state x (M, 12), controls u (M, 4), NED wind w (M, 3) (numpy).  seed 1:
        J = dg/d(p, q, r) [m/s^2 / (rad/s)] instead (the duals seeded on the rates)."""
        x, u, w = (np.ascontiguousarray(a, dtype=float).reshape(-1, a.shape[-1]) for a in (x, u, w))
        if x.shape[1] != 12 or u.shape != (len(x), 4) or w.shape != (len(x), 3):
            raise ValueError(
                f"x, u, w: expected (M, 12), (M, 4), (M, 3), got {x.shape}, {u.shape}, {w.shape}"
            )
        res, counts = np.empty((len(x), 12)), np.zeros(3, dtype=np.int64)
        for i, j, work in chunks(len(x), self.work):
            _eval(x[i:j], u[i:j], w[i:j], self.tables, work, res[i:j], counts, int(seed))
        return res[:, :3], res[:, 3:].reshape(-1, 3, 3), counts

    def preconditioner(self, x, u, r_inv: float):
        """K0^-1 (N, 3, 3) of one flight (x (N, 12), u (N, 4)) and the outside-box counts."""
        x, u = (np.ascontiguousarray(a, dtype=float) for a in (x, u))
        if x.ndim != 2 or x.shape[1] != 12 or u.shape != (len(x), 4):
            raise ValueError(f"x, u: expected (N, 12), (N, 4), got {x.shape}, {u.shape}")
        P, counts = np.empty((len(x), 3, 3)), np.zeros(3, dtype=np.int64)
        for i, j, work in chunks(len(x), self.work):
            _preconditioner(x[i:j], u[i:j], float(r_inv), self.tables, work, P[i:j], counts)
        return P, counts

    def sequential(self, x, u, z, valid, P_shared, gauss_newton: bool, coef):
        """The VT's sequential recursion over B flights of N samples (`_vt_sequential`): x, u,
        z time-major (N, B, m) numpy (`held_time_major`; x and u may be (N, 1, m), one state
        shared by all flights), valid (B, N).  Returns (w entering
        each sample (B, N, 3), the residual's norm |z - g| (B, N), outside-box counts)."""
        x, u, z = (np.ascontiguousarray(a, dtype=float) for a in (x, u, z))
        ok = np.ascontiguousarray(np.swapaxes(valid, 0, 1), dtype=np.bool_)
        N, B = ok.shape
        # compiled loops do not check bounds: a wrong shape here would write past the arrays
        for name, a, m in (("x", x, 12), ("u", u, 4), ("z", z, 3)):
            if a.shape != (N, B, m) and (name == "z" or a.shape != (N, 1, m)):
                raise ValueError(f"{name}: expected time-major ({N}, {B}, {m}), got {a.shape}")
        if P_shared is not None and np.shape(P_shared) != (N, 3, 3):
            raise ValueError(f"P_shared: expected ({N}, 3, 3), got {np.shape(P_shared)}")
        out, rnorm = np.empty((N, B, 3)), np.empty((N, B))
        counts = np.zeros(3, dtype=np.int64)
        P = np.zeros((0, N, 3, 3)) if P_shared is None else np.ascontiguousarray(P_shared[None])
        coef = tuple(float(c) for c in coef)
        _vt_sequential(
            x, u, z, ok, P, int(gauss_newton), coef, self.tables, self.work(B), out, rnorm,
            counts,
        )  # fmt: skip
        return np.swapaxes(out, 0, 1), rnorm.T, counts


def dummy_tables():
    """Tiny tables and (m, L, H) of the real ones' types, for compiling the kernels' entry
    points (`warm_up`; sizes are not part of the compiled types)."""
    m, L, H, n = 3, 2, 4, 4
    z = np.zeros
    net = (z((2, L * H)), z(L * H), z((L, H, H)), z((L, H, H)), z((L, H)), z((L, H)),
           np.zeros(L, dtype=np.int64), z(3))  # fmt: skip
    prm = z(N_PRM)
    prm[[MASS, RHO, AREA, DIAM, FS, VT, OMEGA, FLOOR, ITER, V_HI, M_POW]] = (
        1.0, 1.2, 0.5, 0.8, 1.0, 150.0, 100.0, 0.01, 2.0, 45.0, m,
    )  # fmt: skip
    knots = np.linspace(0.0, 45.0, n)
    tables = (
        prm, knots, knots[1:-1].copy(), z((n - 1, 4, 3)), z((n - 1, 6, 4 * m + 28)), net, net,
        z((3, 3)), np.array([-1.0, 1.0, 0.0, 10.0, -1.0, 1.0]),
    )  # fmt: skip
    return tables, (m, L, H)


def warm_up() -> bool:
    """Compile the kernel's entry points (or load them from numba's on-disk cache) for the
    types `NetworkKernel` passes, on tiny dummy tables: processes started afterwards load
    them instead of each compiling them (~30 s).  The test suite's controller calls this
    before its workers start.  Imports no torch.  Returns whether numba is there."""
    if numba is None:
        return False
    kernel = NetworkKernel.__new__(NetworkKernel)
    kernel.tables, kernel._shape = dummy_tables()
    z = np.zeros
    x, u = z((2, 12)), z((2, 4))
    x[:, 0] = 20.0
    kernel.jacobian(x, u, z((2, 3)))
    P, _ = kernel.preconditioner(x, u, 1.0)
    xt, ut, zt = x[:, None].copy(), u[:, None].copy(), z((2, 1, 3))
    kernel.sequential(xt, ut, zt, np.ones((1, 2), bool), P, True, (0.9, 0.01, 0.01, 1, 1, 1))
    same_flights(x[:, None].copy())
    traj = np.empty((2, 3))
    recursion_one(z((2, 3)), z((2, 3, 3)), np.ones(2, bool), z(3), z(3), 0.9, 0.01, traj,
                  traj.copy(), z(3))  # fmt: skip
    return True


# steps a flight's rows are copied in at a time: its 256 x 12 doubles stay in cache while
# they are scattered to the time-major rows (measured 1000 x 5001 x 12: 0.39 s against 0.42
# flight-major and 0.85 for numpy's transposed copy)
HOLD_BLOCK = 256
_BIG = float(np.finfo(float).max)


@_jit
def _hold_transpose(v, valid, first, out):
    """`held_time_major`'s loop: out[n, b] = v[b, last valid n' <= n (first valid one before
    it)], non-finite values as `np.nan_to_num` makes them."""
    B, N, m = v.shape
    last = first.copy()
    for n0 in range(0, N, HOLD_BLOCK):
        n1 = min(N, n0 + HOLD_BLOCK)
        for b in range(B):
            src = last[b]
            for n in range(n0, n1):
                if valid[b, n]:
                    src = n
                for j in range(m):
                    a = v[b, src, j]
                    if not math.isfinite(a):
                        a = 0.0 if a != a else (_BIG if a > 0 else -_BIG)
                    out[n, b, j] = a
            last[b] = src


def held_time_major(v: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """`base.hold_last` (invalid samples replaced by the last valid one, the first valid one
    before it; NaN -> 0) of (B, N, m) v, laid out time-major (N, B, m), in one compiled pass
    (numpy's gather, isfinite check and transposed copy were 2.9 s of the bench's 1000 x
    5001-sample batch, this is ~0.7 s)."""
    v = np.ascontiguousarray(v, dtype=float)
    valid = np.ascontiguousarray(valid, dtype=np.bool_)
    B, N, m = v.shape
    if valid.shape != (B, N):
        raise ValueError(f"valid: expected ({B}, {N}), got {valid.shape}")
    out = np.empty((N, B, m))
    _hold_transpose(v, valid, valid.argmax(axis=1), out)
    return out


@_jit
def same_flights(a) -> bool:
    """Whether every flight of a (B, N, m) batch has exactly the first one's values (NaN
    differs from itself; stops at the first difference, so distinct flights are told apart
    at once, where numpy's comparison reads the whole batch)."""
    B, N, m = a.shape
    for b in range(1, B):
        for n in range(N):
            for j in range(m):
                if a[b, n, j] != a[0, n, j]:
                    return False
    return True


def _plan_arrays(W: np.ndarray):
    """The schedule plan's W (n - 1, F, 6) for `_terms`, transposed (n - 1, 6, F)."""
    return np.ascontiguousarray(W.transpose(0, 2, 1))


def _net_arrays(fused, r: int = 3):
    """`export._fused` (L, H, w0, b0, w1, b1, w2, c) as `_net_batch`'s arrays: w0 (2, L H), b0
    (L H,), layer 2 (L, H in, H out) (the blocks of a block-diagonal layer) and its transpose,
    b1 (L, H), each network's output weights (L, H) and column (L,) among the first r
    columns (3: the forces), c (r,)."""
    # torch tensors to numpy (this module does not import torch: `warm_up` runs without it)
    L, H, w0, b0, w1, b1, w2, c = (t.numpy() if hasattr(t, "numpy") else t for t in fused)
    if w1.ndim == 2:
        w1 = np.stack([w1[i * H : (i + 1) * H, i * H : (i + 1) * H] for i in range(L)])
    w2 = w2[:, :r].reshape(L, H, r)
    used = np.abs(w2).max(1) > 0  # (L, r): the column each network writes (folded: one)
    if (used.sum(1) > 1).any():
        raise ValueError("a folded network writes more than one column")
    col = np.where(used.any(1), used.argmax(1), 0).astype(np.int64)
    return (
        np.ascontiguousarray(w0, dtype=float),
        np.ascontiguousarray(b0, dtype=float).reshape(L * H),
        np.ascontiguousarray(w1, dtype=float),
        np.ascontiguousarray(w1.transpose(0, 2, 1), dtype=float),
        np.ascontiguousarray(b1, dtype=float).reshape(L, H),
        np.ascontiguousarray(w2[np.arange(L), :, col], dtype=float),
        col,
        np.ascontiguousarray(c[:r], dtype=float),
    )
