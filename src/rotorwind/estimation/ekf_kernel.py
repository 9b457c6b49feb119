"""The EKF's compiled parts (numba, issue 14): the network vehicle model's right-hand side
f_NN(x, u, w) (values) for the window sweeps' batched model calls, and the sweeps' linearised
recursion (`affine_sweep`).

The EKF's window sweeps evaluate f_NN at every RK4 stage point of their window (250 samples,
~105 sweeps on a 50 s flight): through the torch model (`VehicleModel.rhs` with
`NetworkLoads`, forces and moments) that was ~10 us a point and two thirds of the filter's
time (with the window of 1000 samples then).  This module is the
same function in compiled loops, values only (the sweeps need no derivative of it): the
per-sample physics sample by sample around the two network groups (all six coefficients
each), which run layer by layer over the batch (`vt_kernel`'s tanh and layer layout), then
the shared 6-DOF equations (`dynamics.rigid_body_rhs`).  A second implementation of the
network model, held to it by `tests/test_ekf_kernel.py`, and used only where it is that
model (`RhsKernel.for_model` returns None otherwise and the filter keeps the torch path).
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import G
from .vt_kernel import (
    AREA,
    DIAM,
    EPS,
    FLOOR,
    FS,
    ITER,
    M_POW,
    MASS,
    OMEGA,
    RHO,
    THROUGH_MIN,
    TURNED,
    V_HI,
    V_LO,
    VT,
    ScratchCache,
    _inflow_fallback,
    _inflow_start,
    _jit,
    _jit_fast,
    _newton_step,
    chunks,
    dummy_tables,
    kernel_for,
    model_tables,
    numba,
    tanh_inplace,
)

RK4_NODES = (0.5, 0.5, 1.0)  # stage k+1 starts at s_n + a_k dt slope_k
ROWS = (0, 1, 2, 3, 4, 5)  # the six coefficients: forces and moments
# a sample's values in Q (M, NQ): airspeed, alpha, cos/sin beta_h, gamma, (u_r, v_r, w_r),
# R_ib (9, row-major), the schedule's a (6) then b (6, turned) and later the rotor
# coefficients in a's place, V_f, the shroud's k, (cos, sin) of phi and theta
Q_V, Q_AL, Q_CB, Q_SB, Q_GA, Q_REL, Q_R, Q_A, Q_B, Q_VF, Q_K, Q_TRIG = (
    0, 1, 2, 3, 4, 5, 8, 17, 23, 29, 30, 31,
)  # fmt: skip
NQ = 35
# ext: the scalars the moments and the 6-DOF equations add to vt_kernel's: the rotor's moment
# scale and the principal inertias
E_MS, E_IX, E_IY, E_IZ = range(4)


@_jit_fast
def _net_values(A, Bv, w0, b0, w1, w1t, b1, w2, col, c, H1, H2, out):
    """Folded two-hidden-layer tanh networks (`vt_kernel._net_batch`'s arrays, six columns)
    at M samples of inputs A, Bv (M,): out (M, 6) their values.  Layer by layer over all
    samples, layer 2 as one BLAS product per network; H1, H2 (L, M, H) scratch.  The hidden
    layers repeat `_net_batch`'s lines: one compiled helper for both made either kernel
    1.3-1.6x slower (4.0-4.8 against 6.3-6.6 us a point, interleaved runs)."""
    L, H = w1.shape[0], w1.shape[1]
    M = A.shape[0]
    R = out.shape[1]
    for m in range(M):
        for k in range(R):
            out[m, k] = c[k]
    for n in range(L):
        h1, h2 = H1[n], H2[n]
        base = n * H
        for m in range(M):
            a0, b0_ = A[m], Bv[m]
            for o in range(H):
                h1[m, o] = a0 * w0[0, base + o] + b0_ * w0[1, base + o] + b0[base + o]
        tanh_inplace(h1.reshape(M * H))
        np.dot(h1, w1[n], h2)
        for m in range(M):
            for o in range(H):
                h2[m, o] += b1[n, o]
        tanh_inplace(h2.reshape(M * H))
        k = col[n]
        for m in range(M):
            y = 0.0
            for o in range(H):
                y += h2[m, o] * w2[n, o]
            out[m, k] += y


@_jit_fast
def _terms_values(V, alpha, xs, prm, knots, inner, C3, Wt, f, out):
    """`OperatingSchedule.terms` of the six rows, values: out[0:6] the flow-part offset a,
    out[6:12] the body-fixed rest b (not yet turned); xs (7,) the inputs, f (F,) scratch
    (`vt_kernel._terms` on values)."""
    lo, hi = prm[V_LO], prm[V_HI]
    vc = min(max(V, lo), hi)
    k = 0
    for i in range(inner.shape[0]):  # torch.bucketize(right=True): inner knots <= v
        if inner[i] <= vc:
            k = i + 1
    t = vc - knots[k]
    t2 = t * t
    T = (t2 * t, t2, t, 1.0)
    a0, dlo, dhi = 0.0, 0.0, 0.0
    for i in range(4):
        a0 += C3[k, i, 0] * T[i]
        dlo += C3[k, i, 1] * T[i]
        dhi += C3[k, i, 2] * T[i]
    d = alpha - a0
    if dhi < d:  # torch.minimum then torch.maximum (NaN stays NaN)
        d = dhi
    if d < dlo:
        d = dlo
    m = int(prm[M_POW])
    for i in range(4):  # features: T_i d^j (4 m), then T_i x_j (28)
        pv = 1.0
        for j in range(m):
            f[i * m + j] = T[i] * pv
            pv *= d
        for j in range(7):
            f[4 * m + i * 7 + j] = T[i] * xs[j]
    for o in range(out.shape[0]):
        s = 0.0
        for col in range(4 * m + 28):
            s += f[col] * Wt[k, o, col]
        out[o] = s


@_jit
def _turn(v, i, c, s):
    """(v_i, v_i+1) <- (v_i c - v_i+1 s, v_i s + v_i+1 c): `aero.to_body` on one pair."""
    a, b = v[i], v[i + 1]
    v[i], v[i + 1] = a * c - b * s, a * s + b * c


@_jit
def _front(x, u, w, prm, knots, inner, C3, Wt, xs, f, q):
    """One sample up to the rotor networks: frame, flow angles and the schedule's terms
    (into q).  The torch model's arithmetic (`VehicleModel._loads`, `NetworkLoads.__call__`)."""
    cf, sf = math.cos(x[3]), math.sin(x[3])
    ct, st = math.cos(x[4]), math.sin(x[4])
    cp, sp = math.cos(x[5]), math.sin(x[5])
    q[Q_TRIG], q[Q_TRIG + 1], q[Q_TRIG + 2], q[Q_TRIG + 3] = cf, sf, ct, st  # for `_back`
    R = q[Q_R : Q_R + 9]
    R[0], R[1], R[2] = ct * cp, sf * st * cp - cf * sp, cf * st * cp + sf * sp
    R[3], R[4], R[5] = ct * sp, sf * st * sp + cf * cp, cf * st * sp - sf * cp
    R[6], R[7], R[8] = -st, sf * ct, cf * ct
    ur = x[0] - (R[0] * w[0] + R[3] * w[1] + R[6] * w[2])
    vr = x[1] - (R[1] * w[0] + R[4] * w[1] + R[7] * w[2])
    wr = x[2] - (R[2] * w[0] + R[5] * w[1] + R[8] * w[2])
    q[Q_REL], q[Q_REL + 1], q[Q_REL + 2] = ur, vr, wr
    vh = math.sqrt(ur * ur + vr * vr + EPS * EPS)  # aero.flow
    V = math.sqrt(vh * vh + wr * wr)
    cb, sb = ur / vh, vr / vh
    q[Q_V], q[Q_AL], q[Q_CB], q[Q_SB], q[Q_GA] = V, math.atan2(wr, vh), cb, sb, V / prm[VT]
    om = prm[OMEGA]
    xs[0], xs[1], xs[2] = x[6] / om, x[7] / om, x[8] / om
    xs[3], xs[4], xs[5], xs[6] = u[0], u[1], u[2], u[3]
    turned = prm[TURNED] > 0.5
    c, s = 1.0, 0.0
    if turned:  # schedule._direction, then wind_frame_inputs: turned by -beta_h
        none = 1.0 if cb * cb + sb * sb < 0.5 else 0.0
        c, s = cb * (1.0 - none) + none, sb * (1.0 - none)
        for i in (0, 3):
            a, b = xs[i], xs[i + 1]
            xs[i], xs[i + 1] = c * a + s * b, c * b - s * a
    ab = q[Q_A : Q_A + 12]
    _terms_values(V, q[Q_AL], xs, prm, knots, inner, C3, Wt, f, ab)
    if turned:  # schedule.rows_to_body on b
        _turn(ab, 6, c, s)
        _turn(ab, 9, c, s)


@_jit
def _rotor(q, nn):
    """One sample's rotor coefficients (into q's a slots) from the rotor networks' values nn
    (6,): to_body(NN + a) + b (`NetworkLoads._rotor`)."""
    ab = q[Q_A : Q_A + 12]
    for k in range(6):
        ab[k] += nn[k]
    _turn(ab, 0, q[Q_CB], q[Q_SB])
    _turn(ab, 3, q[Q_CB], q[Q_SB])
    for k in range(6):
        ab[k] += ab[6 + k]


@_jit
def _middle(prm, box, q, li):
    """One sample from its inflow li after the iterations to the shroud networks' inputs:
    `solve_inflow`'s last step, v_R, k and V_f (`aero.velocity_parameter`) into q; the
    out-of-box flags (1 alpha, 2 k, 4 gamma)."""
    vt = prm[VT]
    ur, vr, wr = q[Q_REL], q[Q_REL + 1], q[Q_REL + 2]
    li = _newton_step(li, q[Q_A + 2], (ur * ur + vr * vr) / (vt * vt), wr / vt, prm[FLOOR])
    through = abs(li * vt - wr)
    if through < THROUGH_MIN:  # clamp_min (NaN stays NaN)
        through = THROUGH_MIN
    V = q[Q_V]
    kp = V / through
    q[Q_VF], q[Q_K] = math.sqrt(V * V - wr * wr + through * through), kp
    alpha, gamma = q[Q_AL], q[Q_GA]
    flags = 0
    if alpha < box[0] or alpha > box[1]:
        flags |= 1
    if kp < box[2] or kp > box[3]:
        flags |= 2
    if gamma < box[4] or gamma > box[5]:
        flags |= 4
    return flags


@_jit
def _back(x, prm, ext, srate, q, nn, out):
    """One sample from the shroud networks' values nn (6,): the loads (`NetworkLoads`) and
    x_dot (out (12,), `dynamics.rigid_body_rhs`)."""
    cb, sb, vf = q[Q_CB], q[Q_SB], q[Q_VF]
    _turn(nn, 0, cb, sb)
    _turn(nn, 3, cb, sb)
    fac = prm[DIAM] / 2 / vf
    rp, rq, rr = x[6] * fac, x[7] * fac, x[8] * fac
    for j in range(6):
        nn[j] += rp * srate[0, j] + rq * srate[1, j] + rr * srate[2, j]
    qs = 0.5 * prm[RHO] * vf * vf * prm[AREA]
    qsd = qs * prm[DIAM]
    fs, ms, mass = prm[FS], ext[E_MS], prm[MASS]
    ab = q[Q_A : Q_A + 6]
    ax = (-fs * ab[0] + qs * nn[0]) / mass
    ay = (-fs * ab[1] + qs * nn[1]) / mass
    az = (-fs * ab[2] + qs * nn[2]) / mass
    Lm = ms * ab[3] + qsd * nn[3]
    Mm = ms * ab[4] + qsd * nn[4]
    Nm = ms * ab[5] + qsd * nn[5]
    u, v, w, p, qq, r = x[0], x[1], x[2], x[6], x[7], x[8]
    cf, sf, ct, st = q[Q_TRIG], q[Q_TRIG + 1], q[Q_TRIG + 2], q[Q_TRIG + 3]
    Ix, Iy, Iz = ext[E_IX], ext[E_IY], ext[E_IZ]
    tt = st / ct
    R = q[Q_R : Q_R + 9]
    out[0] = ax - G * st - qq * w + r * v
    out[1] = ay + G * ct * sf - r * u + p * w
    out[2] = az + G * ct * cf - p * v + qq * u
    out[3] = p + (sf * qq + cf * r) * tt
    out[4] = cf * qq - sf * r
    out[5] = (sf * qq + cf * r) / ct
    out[6] = ((Iy - Iz) * qq * r + Lm) / Ix
    out[7] = ((Iz - Ix) * p * r + Mm) / Iy
    out[8] = ((Ix - Iy) * p * qq + Nm) / Iz
    out[9] = R[0] * u + R[1] * v + R[2] * w
    out[10] = R[3] * u + R[4] * v + R[5] * w
    out[11] = R[6] * u + R[7] * v + R[8] * w


@_jit
def _rhs(x, u, w, tables, ext, work, out, flags):
    """x_dot (out (M, 12)) at M samples (x (M, 12), u (M, 4), w (M, 3)) and each sample's
    out-of-box flags (1 alpha, 2 k, 4 gamma).  The per-sample phases around the two batched
    network evaluations, the inflow's Newton iterations across the samples (as
    `vt_kernel._eval`)."""
    prm, knots, inner, C3, Wt, rot, shr, srate, box = tables
    xs, f, Q, NA, NB, NN, H1, H2, LI = work
    M = x.shape[0]
    for m in range(M):
        _front(x[m], u[m], w[m], prm, knots, inner, C3, Wt, xs, f, Q[m])
        NA[m], NB[m] = Q[m, Q_AL], Q[m, Q_GA]
    _net_values(NA, NB, *rot, H1, H2, NN)
    vt, floor, iters = prm[VT], prm[FLOOR], int(prm[ITER])
    vt2 = vt * vt
    for m in range(M):
        _rotor(Q[m], NN[m])
        q = Q[m]
        LI[0, m] = q[Q_A + 2]
        LI[1, m] = (q[Q_REL] * q[Q_REL] + q[Q_REL + 1] * q[Q_REL + 1]) / vt2
        LI[2, m] = q[Q_REL + 2] / vt
        LI[3, m] = _inflow_start(LI[0, m], LI[2, m])
    for _ in range(iters):
        for m in range(M):
            LI[3, m] = _newton_step(LI[3, m], LI[0, m], LI[1, m], LI[2, m], floor)
    for m in range(M):
        li = _inflow_fallback(LI[3, m], LI[0, m], LI[1, m], LI[2, m], floor)
        flags[m] = _middle(prm, box, Q[m], li)
        NB[m] = Q[m, Q_K]
    _net_values(NA, NB, *shr, H1, H2, NN)
    for m in range(M):
        _back(x[m], prm, ext, srate, Q[m], NN[m], out[m])


@_jit
def affine_sweep(Mcl, KC, seg, oks, rho, dt, d, dst):
    """The recursion linearised about the stored points, from d_0 = 0 (the committed state):
    each window step an RK4 step of the error system e' = (Mcl + gap_k KC) e, gap_k = 1 -
    oks[.., k] (1 at stages without innovation), with the residuals rho (B, W, 4, 15) added
    to stages 2-4 (rho[.., 0..2]) and to the end point (rho[.., 3]).  Mcl = A_a - K C, KC
    (S, 15, 15): the closed loop and K C of each gain segment, seg (B, W) each step's.  Writes
    the nodes' deviations d (B, W + 1, 15) and the stage points' dst (B, W, 4, 15).

    One pass of 15 x 15 mat-vecs per step: the only sequential part of a sweep (the affine
    chain d_n+1 = Phi_n d_n + c_n, evaluated directly; numpy's batched products with the
    transitions Phi built first took ~4x longer at W = 1000)."""
    B, W = seg.shape
    n_s = Mcl.shape[1]
    slopes = np.empty((4, n_s))
    v = np.empty(n_s)
    for b in range(B):
        d[b, 0] = 0.0
        for n in range(W):
            M, K, dn = Mcl[seg[b, n]], KC[seg[b, n]], d[b, n]
            for k in range(4):
                for i in range(n_s):
                    v[i] = dn[i] if k == 0 else dn[i] + RK4_NODES[k - 1] * dt * slopes[k - 1, i]
                    if k > 0:
                        v[i] += rho[b, n, k - 1, i]
                dst[b, n, k] = v
                gap = 1.0 - oks[b, n, k]
                for i in range(n_s):
                    acc, acc_k = 0.0, 0.0
                    for j in range(n_s):
                        acc += M[i, j] * v[j]
                        acc_k += K[i, j] * v[j]
                    slopes[k, i] = acc + gap * acc_k
            for i in range(n_s):
                incr = slopes[0, i] + 2 * slopes[1, i] + 2 * slopes[2, i] + slopes[3, i]
                d[b, n + 1, i] = dn[i] + dt / 6 * incr + rho[b, n, 3, i]


@_jit
def stage_slopes(f, K, zs, S, oks, decay, D):
    """Eq. (35) at the window's stage points from f_NN's values f (B, W, 4, 12): D (B, W, 4,
    15) = [f; 0] + K (z - x) ok - [0; decay w], K (B, W, 15, 12) each step's gain, zs (B, W, 4,
    12), S (B, W, 4, 15), oks (B, W, 4).  (numpy's einsum for the K products was ~8 % of the
    filter's time.)"""
    B, W = oks.shape[0], oks.shape[1]
    e = np.empty(12)
    for b in range(B):
        for n in range(W):
            Kn = K[b, n]
            for k in range(4):
                ok, s, out = oks[b, n, k], S[b, n, k], D[b, n, k]
                for j in range(12):
                    e[j] = (zs[b, n, k, j] - s[j]) * ok
                for i in range(15):
                    acc = 0.0
                    for j in range(12):
                        acc += Kn[i, j] * e[j]
                    out[i] = acc + (f[b, n, k, i] if i < 12 else -decay * s[i])


@_jit
def rk4_residuals(G, T, D, dt, rho):
    """rho (B, W, 4, 15): how far the window's stored points are from RK4 with the slopes D at
    them (`relaxation.WindowRelaxation._residuals`): stages 2-4 against G_n + a_k dt D_k, the
    next node against G_n + dt / 6 (D_1 + 2 D_2 + 2 D_3 + D_4).  G (B, W + 1, 15) the nodes,
    T (B, W, 3, 15) the stage points 2-4."""
    B, W = T.shape[0], T.shape[1]
    for b in range(B):
        for n in range(W):
            g0, g1, d = G[b, n], G[b, n + 1], D[b, n]
            for k in range(3):
                a = RK4_NODES[k] * dt
                for i in range(15):
                    rho[b, n, k, i] = g0[i] + a * d[k, i] - T[b, n, k, i]
            for i in range(15):
                incr = d[0, i] + 2 * d[1, i] + 2 * d[2, i] + d[3, i]
                rho[b, n, 3, i] = g0[i] + dt / 6 * incr - g1[i]


class RhsKernel(ScratchCache):
    """The compiled f_NN of one network vehicle model (see module doc)."""

    def __init__(self, model):
        self.tables, self._shape = model_tables(model, ROWS)
        P, loads = model.params, model.loads
        self.ext = np.array([loads.ms, *P.inertia], dtype=float)

    @classmethod
    def for_model(cls, model):
        """The kernel of `model`, or None where the compiled model does not reproduce it
        (`vt_kernel.kernel_for`).  Memoised on the load model."""
        return kernel_for(cls, model, "_ekf_kernel", ROWS)

    def _new_work(self, M: int):
        """Scratch of `_rhs` for M samples: inputs (7,), features (4 m + 28,), Q (M, NQ),
        network inputs (M,) x 2 and outputs (M, 6), hidden layers (L, M, H) x 2, inflow
        rows (4, M)."""
        m, L, H = self._shape
        z = np.zeros
        return (
            z(7), z(4 * m + 28), z((M, NQ)), z(M), z(M), z((M, 6)), z((L, M, H)), z((L, M, H)),
            z((4, M)),
        )  # fmt: skip

    def rhs(self, x, u, w):
        """(x_dot (..., 12), out-of-box masks (..., 3) of (alpha, k, gamma)) at states x
        (..., 12), controls u (..., 4) and NED winds w (..., 3) of one leading shape (numpy),
        in chunks of `vt_kernel.EVAL_CHUNK` samples (`vt_kernel.chunks`)."""
        shape = np.shape(x)[:-1]
        x, u, w = (np.ascontiguousarray(a, dtype=float) for a in (x, u, w))
        if x.shape[-1:] != (12,) or u.shape != (*shape, 4) or w.shape != (*shape, 3):
            raise ValueError(
                f"x, u, w: expected (..., 12), (..., 4), (..., 3), got {x.shape}, {u.shape}, "
                f"{w.shape}"
            )
        x, u, w = x.reshape(-1, 12), u.reshape(-1, 4), w.reshape(-1, 3)
        M = len(x)
        out, flags = np.empty((M, 12)), np.empty(M, dtype=np.int64)
        for i, j, wk in chunks(M, self.work):
            _rhs(x[i:j], u[i:j], w[i:j], self.tables, self.ext, wk, out[i:j], flags[i:j])
        masks = (flags[:, None] >> np.arange(3)) & 1
        return out.reshape(*shape, 12), masks.astype(bool).reshape(*shape, 3)


def solve_window(Mcl, KC, seg, oks, rho, dt):
    """The deviations d (B, W + 1, 15) of the nodes and dst (B, W, 4, 15) of the stage points
    by `affine_sweep`."""
    B, W = seg.shape
    d, dst = np.empty((B, W + 1, 15)), np.empty((B, W, 4, 15))
    args = (Mcl, KC, np.asarray(seg, dtype=np.int64), oks, rho)
    affine_sweep(*(np.ascontiguousarray(a, dtype=a.dtype) for a in args), float(dt), d, dst)
    return d, dst


def warm_up() -> bool:
    """Compile `_rhs` and `affine_sweep` (or load them from numba's on-disk cache) for the
    types the filter passes, on tiny dummy tables (`vt_kernel.warm_up`'s; ~15 s cold).
    Imports no torch.  Returns whether numba is there."""
    if numba is None:
        return False
    kernel = RhsKernel.__new__(RhsKernel)
    kernel.tables, kernel._shape = dummy_tables()
    kernel.ext = np.ones(4)
    x = np.zeros((2, 12))
    x[:, 0] = 20.0
    kernel.rhs(x, np.zeros((2, 4)), np.zeros((2, 3)))
    M = np.zeros((1, 15, 15))
    seg = np.zeros((1, 2), dtype=np.int64)
    solve_window(M, M, seg, np.ones((1, 2, 4)), np.zeros((1, 2, 4, 15)), 0.01)
    S, D = np.zeros((1, 2, 4, 15)), np.empty((1, 2, 4, 15))
    stage_slopes(np.zeros((1, 2, 4, 12)), np.zeros((1, 2, 15, 12)), S[..., :12].copy(), S,
                 np.ones((1, 2, 4)), 0.0, D)  # fmt: skip
    rk4_residuals(np.zeros((1, 3, 15)), np.zeros((1, 2, 3, 15)), D, 0.01, np.empty_like(D))
    return True
