"""Kalman filter, Rauch-Tung-Striebel smoother and innovation likelihood of the linearised
wind problem, batched over K parameter candidates: the production recursions are compiled
(`kalman_kernel`), the numpy step-by-step ones (`*_sequential`, `tv_filter`, `tv_smoother`)
are their references.

The accelerometer model linearised at a trajectory w_bar,
    z_n = g(x_n, u_n, w_bar_n) + J_n (w_n - w_bar_n) + v_n,   v_n ~ N(0, R_n),
is the linear measurement y_n = z_n - g_n + J_n w_bar_n = J_n w_n + v_n.  Its information about
w_n, Lam_n = J^T R^-1 J and eta_n = J^T R^-1 y_n, is summed over blocks of `block` samples
(block = 1: each sample; > 1: the wind taken constant over the block, used by the tuning) and
turned into a pseudo-measurement of the wind, m_b = Lam_b^-1 eta_b with covariance Lam_b^-1.
With J_n invertible that is the same measurement (m_n = J_n^-1 y_n), so the filter sees
m_b = C s_b + noise with a constant C and no 3 x 3 Jacobian in its loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .kalman_kernel import candidates_loglik, constant_filter, rts, varying_filter
from .wind_process import Discrete

LOG_2PI = float(np.log(2.0 * np.pi))
_MAX_COND = 1e12  # a block whose information is this ill-conditioned carries no measurement


@dataclass
class PseudoMeasurements:
    """Wind pseudo-measurements of M blocks: m (M, 3) [m/s], R (M, 3, 3), ok (M,) bool."""

    m: np.ndarray
    R: np.ndarray
    ok: np.ndarray
    block: int


def pseudo_measurements(J, resid, Rn, w_bar, ok, block: int = 1) -> PseudoMeasurements:
    """From J (N,3,3), residual z - g (N,3), R_n (N,3,3), w_bar (N,3), ok (N,) (see module)."""
    N = len(resid)
    Rinv = _inv3(Rn)
    JtRi = np.swapaxes(J, -1, -2) @ Rinv
    y = resid + np.einsum("nij,nj->ni", J, w_bar)
    lam = JtRi @ J * ok[:, None, None]
    eta = np.einsum("nij,nj->ni", JtRi, y) * ok[:, None]
    M = -(-N // block)
    pad = M * block - N
    if pad:
        lam = np.concatenate([lam, np.zeros((pad, 3, 3))])
        eta = np.concatenate([eta, np.zeros((pad, 3))])
    lam = lam.reshape(M, block, 3, 3).sum(1)
    eta = eta.reshape(M, block, 3).sum(1)
    good = _cond_sym(lam) < _MAX_COND
    lam_safe = np.where(good[:, None, None], lam, np.eye(3))
    R = _inv3(lam_safe)
    m = np.einsum("nij,nj->ni", R, eta)
    return PseudoMeasurements(m, R, good, block)


def _inv3(A):
    """Inverses of a stack of 3 x 3 matrices (N, 3, 3) by their adjugates (cross products of the
    rows): np.linalg.inv's values to round-off, ~5x faster on 5000 matrices (LAPACK's call per
    matrix is most of its time)."""
    a0, a1, a2 = A[:, 0], A[:, 1], A[:, 2]
    c0, c1, c2 = np.cross(a1, a2), np.cross(a2, a0), np.cross(a0, a1)
    det = np.einsum("ni,ni->n", a0, c0)
    return np.stack([c0, c1, c2], -1) / det[:, None, None]


def _cond_sym(A):
    """2-norm condition numbers of symmetric matrices (N, 3, 3): |eigenvalue| max / min
    (np.linalg.cond's singular values are those |eigenvalues|; eigvalsh is ~2.5x faster than
    its SVD).  inf or nan for a singular one."""
    ev = np.abs(np.linalg.eigvalsh(A))
    with np.errstate(divide="ignore", invalid="ignore"):
        return ev.max(-1) / ev.min(-1)


def _solve(a, b):
    """np.linalg.solve(a, b) on stacks of small matrices, through torch's batched LU: 2-2.5x
    numpy's at n = 8-17 (the smoother 0.81x end to end; docs/profile.md, "Smoother").  The
    case-3 wind moves by 3e-8 m/s against numpy's LU: the round-off of the 50 s problem (one
    ulp on the accelerometer record moves it by 1.3e-8), 1e-5 of the smallest paper bar."""
    a, b = np.ascontiguousarray(a), np.ascontiguousarray(b)
    return torch.linalg.solve(torch.from_numpy(a), torch.from_numpy(b)).numpy()


def _T(a):
    return np.swapaxes(a, -1, -2)


def _sym(a):
    return 0.5 * (a + _T(a))


@dataclass
class FilterResult:
    """Filtered (xf, Pf) and predicted (xp, Pp) states of K candidates, (M, K, n[, n]);
    innovations e (M, K, 3), their covariance S (M, K, 3, 3), loglik (K,)."""

    xf: np.ndarray
    Pf: np.ndarray
    xp: np.ndarray
    Pp: np.ndarray
    e: np.ndarray
    S: np.ndarray
    loglik: np.ndarray


def _finish(model: Discrete, pm: PseudoMeasurements, xf, Pf) -> FilterResult:
    """Predictions, innovations and likelihood from the filtered states (all vectorised)."""
    F, Q, C = model.F, model.Q, model.C
    xp = np.concatenate([np.zeros_like(xf[:1]), (F @ xf[:-1, ..., None])[..., 0]])
    Pp = np.concatenate([np.broadcast_to(model.P0, Pf[:1].shape), F @ Pf[:-1] @ _T(F) + Q])
    e = pm.m[:, None] - (C @ xp[..., None])[..., 0]
    S = C @ Pp @ _T(C) + pm.R[:, None]
    return FilterResult(xf, Pf, xp, Pp, e, S, innovation_loglik(e, S, pm.ok))


def kalman_filter_sequential(model: Discrete, pm: PseudoMeasurements) -> FilterResult:
    """The Kalman filter step by step (the reference of `kalman_filter`); s_0|-1 ~ N(0, P0)."""
    F, Q, C = model.F, model.Q, model.C
    K, n = F.shape[0], F.shape[-1]
    M = len(pm.m)
    xf, Pf = np.zeros((M, K, n)), np.zeros((M, K, n, n))
    x, P = np.zeros((K, n, 1)), model.P0.copy()
    Ft, Ct = _T(F).copy(), _T(C).copy()
    m, R = pm.m[..., None], pm.R
    ok = pm.ok.tolist()
    for k in range(M):
        if k:
            x = F @ x
            P = F @ P @ Ft + Q
        if ok[k]:
            PCt = P @ Ct
            G = PCt @ np.linalg.inv(C @ PCt + R[k])
            x = x + G @ (m[k] - C @ x)
            P = P - G @ _T(PCt)
            if k % 16 == 0:  # keep P symmetric against round-off
                P = _sym(P)
        xf[k], Pf[k] = x[..., 0], P
    return _finish(model, pm, xf, Pf)


def innovation_loglik_sequential(model: Discrete, pm: PseudoMeasurements) -> np.ndarray:
    """The innovation log-likelihood (K,) of `kalman_filter_sequential` alone (the tuning's
    objective): the same recursion, compiled with the candidates innermost, storing no
    states (`kalman_kernel.candidates_loglik`)."""
    F, Q, C, P0 = (_c(a) for a in (model.F, model.Q, model.C, model.P0))
    ll = np.zeros(F.shape[0])
    candidates_loglik(F, Q, C, P0, _c(pm.m), _c(pm.R), _c(pm.ok, np.bool_), ll)
    return ll


def _c(a, dtype=np.float64):
    return np.ascontiguousarray(a, dtype=dtype)


def kalman_filter(model: Discrete, pm: PseudoMeasurements) -> FilterResult:
    """The Kalman filter of `kalman_filter_sequential`, compiled (`kalman_kernel`)."""
    F, Q, C = (_c(a) for a in (model.F, model.Q, model.C))
    K, n = F.shape[0], F.shape[-1]
    M, d = pm.m.shape
    out = (
        np.zeros((M, K, n)), np.zeros((M, K, n, n)), np.zeros((M, K, n)),
        np.zeros((M, K, n, n)), np.zeros((M, K, d)), np.zeros((M, K, d, d)), np.zeros(K),
    )  # fmt: skip
    R, ok = _c(pm.R), _c(pm.ok, np.bool_)
    constant_filter(F, Q, C, _c(model.P0), _c(pm.m), R, ok, *out)
    return FilterResult(*out)


def innovation_loglik(e, S, ok) -> np.ndarray:
    """sum_k log N(e_k; 0, S_k) over the measured blocks, (K,) (prediction-error decomposition)."""
    sel = np.flatnonzero(ok)
    e, S = e[sel], S[sel]
    _, logdet = np.linalg.slogdet(S)
    quad = np.einsum("mki,mki->mk", e, _solve(S, e[..., None])[..., 0])
    return -0.5 * (quad + logdet + 3 * LOG_2PI).sum(0)


def rts_smoother(model: Discrete, fr: FilterResult):
    """Fixed-interval Rauch-Tung-Striebel smoother (`rts_smoother_sequential`, compiled):
    xs (M, K, n), Ps."""
    xs, Ps = np.empty_like(fr.xf), np.empty_like(fr.Pf)
    states = (_c(a) for a in (fr.xf, fr.Pf, fr.xp, fr.Pp))
    rts(_c(model.F)[None], False, *states, xs, Ps)
    return xs, Ps


def rts_smoother_sequential(model: Discrete, fr: FilterResult):
    """The RTS recursion step by step (the reference of `rts_smoother`)."""
    F = model.F
    xs, Ps = fr.xf.copy(), fr.Pf.copy()
    for k in range(len(xs) - 2, -1, -1):
        G = _T(np.linalg.solve(fr.Pp[k + 1], F @ fr.Pf[k]))
        xs[k] = fr.xf[k] + (G @ (xs[k + 1] - fr.xp[k + 1])[..., None])[..., 0]
        Ps[k] = _sym(fr.Pf[k] + G @ (Ps[k + 1] - fr.Pp[k + 1]) @ _T(G))
    return xs, Ps


def wind_moments(model: Discrete, x: np.ndarray, P: np.ndarray, cand: int = 0):
    """Wind (M, 3) and its covariance (M, 3, 3) of candidate `cand` from states x, P."""
    C = model.C[cand]
    return x[:, cand] @ C.T, C @ P[:, cand] @ C.T


@dataclass
class TimeVarying:
    """A time-varying linear Gaussian model of N steps (one candidate):

        s_n+1 = F_n s_n + b_n + e_n,  e_n ~ N(0, Q_n);   y_n = H_n s_n + v_n,  v_n ~ N(0, R_n);
        s_0 ~ N(m0, P0);  ok (N,) bool: steps whose measurement is used.

    F (N, n, n), b (N, n), Q (N, n, n), H (N, d, n), R (N, d, d), y (N, d); step N-1's F, b, Q
    are not used.  e_n and v_n are independent (a caller with correlated noises decorrelates
    first: `decorrelate`).
    """

    F: np.ndarray
    b: np.ndarray
    Q: np.ndarray
    H: np.ndarray
    R: np.ndarray
    y: np.ndarray
    m0: np.ndarray
    P0: np.ndarray
    ok: np.ndarray


def decorrelate(model: TimeVarying, cross: np.ndarray) -> TimeVarying:
    """The same model with e_n independent of v_n, given cross = E[e_n v_n^T] (N, n, d).

    s_n+1 = F s + b + e + K (y - H s - v) with K = cross R^-1 is the same equation (the bracket
    is zero); its noise e - K v has covariance Q - K cross^T and is independent of v_n.
    """
    K = _T(_solve(model.R, _T(cross)))  # cross R^-1 (R symmetric)
    K = np.where(model.ok[:, None, None], K, 0.0)
    return TimeVarying(
        F=model.F - K @ model.H,
        b=model.b + (K @ model.y[..., None])[..., 0],
        Q=_sym(model.Q - K @ _T(cross)),
        H=model.H,
        R=model.R,
        y=model.y,
        m0=model.m0,
        P0=model.P0,
        ok=model.ok,
    )


def tv_filter(model: TimeVarying):
    """Kalman filter of a time-varying model: filtered (xf, Pf), predicted (xp, Pp), each
    (N, n[, n]), and the innovation log-likelihood (prediction-error decomposition)."""
    N, n = model.b.shape
    xf, Pf = np.zeros((N, n)), np.zeros((N, n, n))
    xp, Pp = np.zeros((N, n)), np.zeros((N, n, n))
    x, P = np.asarray(model.m0, float).copy(), np.asarray(model.P0, float).copy()
    ll = 0.0
    ok = model.ok.tolist()
    for k in range(N):
        xp[k], Pp[k] = x, P
        if ok[k]:
            H = model.H[k]
            PHt = P @ H.T
            S = H @ PHt + model.R[k]
            cho = np.linalg.cholesky(S)
            e = model.y[k] - H @ x
            a = np.linalg.solve(cho, e)
            G = np.linalg.solve(cho.T, np.linalg.solve(cho, PHt.T)).T  # P H^T S^-1
            x = x + G @ e
            P = P - G @ PHt.T
            P = 0.5 * (P + P.T)
            ll -= 0.5 * (a @ a + 2.0 * np.log(np.diag(cho)).sum() + len(e) * LOG_2PI)
        xf[k], Pf[k] = x, P
        x = model.F[k] @ x + model.b[k]
        P = model.F[k] @ P @ model.F[k].T + model.Q[k]
    return xf, Pf, xp, Pp, ll


def tv_smoother(model: TimeVarying):
    """Rauch-Tung-Striebel smoother of a time-varying model: xs (N, n), Ps (N, n, n), loglik."""
    xf, Pf, xp, Pp, ll = tv_filter(model)
    xs, Ps = xf.copy(), Pf.copy()
    for k in range(len(xs) - 2, -1, -1):
        G = np.linalg.solve(Pp[k + 1], model.F[k] @ Pf[k]).T  # Pf F^T Pp^-1 (Pp symmetric)
        xs[k] = xf[k] + G @ (xs[k + 1] - xp[k + 1])
        P = Pf[k] + G @ (Ps[k + 1] - Pp[k + 1]) @ G.T
        Ps[k] = 0.5 * (P + P.T)
    return xs, Ps, ll


def tv_smoother_compiled(model: TimeVarying):
    """`tv_smoother`, compiled (`kalman_kernel`): xs (N, n), Ps (N, n, n), loglik."""
    N, n = model.b.shape
    st = [np.zeros((N, n)), np.zeros((N, n, n)), np.zeros((N, n)), np.zeros((N, n, n))]
    args = [_c(a) for a in (model.F, model.b, model.Q, model.H, model.R, model.y)]
    m0, P0 = _c(model.m0), _c(model.P0)
    ll = varying_filter(*args, m0, P0, _c(model.ok, np.bool_), *st)
    xs, Ps = np.empty((N, 1, n)), np.empty((N, 1, n, n))
    rts(args[0][:, None].copy(), True, *(a[:, None] for a in st), xs, Ps)
    return xs[:, 0], Ps[:, 0], float(ll)
