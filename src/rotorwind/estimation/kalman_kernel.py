"""The linear-Gaussian recursions of `ekf_accel` and `smoother`, compiled (numba, issue 14):
the Kalman filter, its innovation likelihood and the Rauch-Tung-Striebel smoother, step by
step.

The numpy versions spend their time in call overhead on 3- to 17-state matrices: ~15 calls a
step sequentially (`linear_gaussian.kalman_filter_sequential`, `tv_filter`), or the
associative scans that batched those calls (~2 sqrt(N) operator calls on stacks, which did
about 3x the arithmetic: 1.1 s of the smoother's 4.5 s on case 3).  Compiled, the plain
recursion costs its arithmetic: a few microseconds a step.  The numpy step-by-step versions
stay as the references (`tests/test_ekf_accel.py`, `tests/test_smoother_joint.py`).

Linear solves are LU with partial pivoting (LAPACK's gesv, as `np.linalg.solve`); log det S
comes from the same factors.  A singular matrix gives inf/nan, which the callers report
(a non-finite wind estimate is an error there).
"""

from __future__ import annotations

import math

import numpy as np

from .vt_kernel import _inline, _jit, _jit_fast, numba

LOG_2PI = float(np.log(2.0 * np.pi))


@_jit
def _lu_solve(A, B):
    """A X = B: A (n, n) is overwritten by its LU factors, B (n, m) by X (partial pivoting).
    Returns log |det A|."""
    n, m = A.shape[0], B.shape[1]
    logdet = 0.0
    for j in range(n):
        p, best = j, abs(A[j, j])
        for i in range(j + 1, n):
            if abs(A[i, j]) > best:
                p, best = i, abs(A[i, j])
        if p != j:
            for k in range(n):
                A[j, k], A[p, k] = A[p, k], A[j, k]
            for c in range(m):
                B[j, c], B[p, c] = B[p, c], B[j, c]
        piv = A[j, j]
        logdet += math.log(abs(piv))
        for i in range(j + 1, n):
            f = A[i, j] / piv
            A[i, j] = f
            for k in range(j + 1, n):
                A[i, k] -= f * A[j, k]
            for c in range(m):
                B[i, c] -= f * B[j, c]
    # back substitution row by row, the columns innermost (contiguous; each entry's sum in
    # the same order as column by column, so the same bits)
    for i in range(n - 1, -1, -1):
        for k in range(i + 1, n):
            a = A[i, k]
            for c in range(m):
                B[i, c] -= a * B[k, c]
        for c in range(m):
            B[i, c] /= A[i, i]
    return logdet


@_jit_fast
def _mm(A, B, out, t: bool):
    """out = A B (t: A B^T), loops whose innermost index is contiguous in both operands
    (numpy's products cost ~1 us a call at these sizes)."""
    n, p = A.shape
    if t:
        for i in range(n):
            for j in range(B.shape[0]):
                acc = 0.0
                for k in range(p):
                    acc += A[i, k] * B[j, k]
                out[i, j] = acc
        return
    m = B.shape[1]
    for i in range(n):
        for j in range(m):
            out[i, j] = 0.0
        for k in range(p):
            a = A[i, k]
            if a != 0.0:  # F and C are sparse (axis blocks, a few observed states)
                for j in range(m):
                    out[i, j] += a * B[k, j]


@_jit
def _mv(A, x, out):
    """out = A x."""
    for i in range(A.shape[0]):
        acc = 0.0
        for k in range(A.shape[1]):
            acc += A[i, k] * x[k]
        out[i] = acc


@_jit
def _predict(F, Q, x, P, tmp, tmpT, xt):
    """(x, P) <- (F x, F P F^T + Q) in place, F P F^T as F (F P)^T (P symmetric) so that
    both products skip F's zeros; tmp, tmpT (n, n), xt (n,) scratch."""
    _mv(F, x, xt)
    x[:] = xt
    _mm(F, P, tmp, False)
    tmpT[:] = tmp.T
    _mm(F, tmpT, P, False)
    P += Q


@_jit
def _update(x, P, H, R, y, e, S, work):
    """The measurement update of (x, P) by y = H s + v, v ~ N(0, R), in place: e, S the
    innovation and its covariance (written); work = (P H^T (n, d), H P (d, n), S's factors
    (d, d), S^-1 [H P | e] (d, n + 1)).  Returns the step's log-likelihood term."""
    PHt, HP, A, X, row = work
    n, d = x.shape[0], y.shape[0]
    _innovation(x, P, H, R, y, e, S, PHt, HP)
    A[:] = S
    for i in range(d):
        for j in range(n):
            X[i, j] = PHt[j, i]
        X[i, n] = e[i]
    logdet = _lu_solve(A, X)
    quad = 0.0
    for i in range(d):
        quad += e[i] * X[i, n]
    for i in range(n):  # row i of P H^T S^-1 [H P | e], X's rows innermost (contiguous)
        row[:] = 0.0
        for k in range(d):
            a = PHt[i, k]
            for j in range(n + 1):
                row[j] += a * X[k, j]
        x[i] += row[n]
        for j in range(n):
            P[i, j] -= row[j]
    for i in range(n):  # symmetric against round-off
        for j in range(i):
            P[i, j] = P[j, i] = 0.5 * (P[i, j] + P[j, i])
    return -0.5 * (quad + logdet + d * LOG_2PI)


@_jit
def _innovation(x, P, H, R, y, e, S, PHt, HP):
    """e = y - H x, S = H P H^T + R (HP = H P and PHt = P H^T = (H P)^T written, P
    symmetric)."""
    _mm(H, P, HP, False)
    PHt[:] = HP.T
    _mm(H, PHt, S, False)
    S += R
    _mv(H, x, e)
    for i in range(e.shape[0]):
        e[i] = y[i] - e[i]


@_jit
def _work(n, d):
    """Scratch of the updates: P H^T, H P, S's factors, S^-1 [H P | e], a row of the gain's
    product."""
    return (
        np.zeros((n, d)),
        np.zeros((d, n)),
        np.zeros((d, d)),
        np.zeros((d, n + 1)),
        np.zeros(n + 1),
    )


@_jit
def constant_filter(F, Q, C, P0, m, R, ok, xf, Pf, xp, Pp, e, S, ll):
    """Kalman filter of K candidate models s_k+1 = F s_k + w (Q), m_k = C s_k + v (R_k),
    s_0 ~ N(0, P0): F, Q, P0 (K, n, n), C (K, d, n); m (M, d), R (M, d, d), ok (M,) bool.
    Writes ll (K,), the filtered and predicted states and covariances (M, K, n[, n]), the
    innovations e (M, K, d) and their covariances S (M, K, d, d)
    (`linear_gaussian.FilterResult`)."""
    K, n = F.shape[0], F.shape[1]
    M, d = m.shape
    x, P, tmp, tmpT, xt = (
        np.zeros(n),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros((n, n)),
        np.zeros(n),
    )
    work = _work(n, d)
    for c in range(K):
        x[:] = 0.0
        P[:] = P0[c]
        ll[c] = 0.0
        for k in range(M):
            if k:
                _predict(F[c], Q[c], x, P, tmp, tmpT, xt)
            xp[k, c], Pp[k, c] = x, P
            if ok[k]:
                ll[c] += _update(x, P, C[c], R[k], m[k], e[k, c], S[k, c], work)
            else:
                _innovation(x, P, C[c], R[k], m[k], e[k, c], S[k, c], work[0], work[1])
            xf[k, c], Pf[k, c] = x, P


@_inline
def _sub_row(y, l, z):
    """y (m, K) -= l (K,) * z (m, K): one step of a triangular solve for every candidate."""
    for j in range(y.shape[0]):
        for c in range(y.shape[1]):
            y[j, c] -= l[c] * z[j, c]


@_inline
def _div_row(y, l):
    """y (m, K) /= l (K,): a triangular solve's division by its diagonal, every candidate."""
    for j in range(y.shape[0]):
        for c in range(y.shape[1]):
            y[j, c] /= l[c]


@_jit_fast
def candidates_loglik(F, Q, C, P0, m, R, ok, ll):
    """The innovation log-likelihood ll (K,) of `constant_filter` alone, for many candidates
    (the tuning's): the same recursion with the candidates innermost, so that every product
    vectorises across them (47 candidates of 8 states: one step of one candidate in ~0.3
    instead of ~4 us); S by its Cholesky factor (S = C P C^T + R is positive definite)."""
    K, n = F.shape[0], F.shape[1]
    M, d = m.shape
    Ft, Qt, P = np.empty((n, n, K)), np.empty((n, n, K)), np.empty((n, n, K))
    Ct = np.empty((d, n, K))
    for c in range(K):
        for i in range(n):
            for j in range(n):
                Ft[i, j, c], Qt[i, j, c], P[i, j, c] = F[c, i, j], Q[c, i, j], P0[c, i, j]
        for a in range(d):
            for j in range(n):
                Ct[a, j, c] = C[c, a, j]
    x, xt, T = np.zeros((n, K)), np.empty((n, K)), np.empty((n, n, K))
    HP, S, L = np.empty((d, n, K)), np.empty((d, d, K)), np.zeros((d, d, K))
    Y, acc = np.empty((d, n + 1, K)), np.empty(K)
    ll[:] = 0.0
    for k in range(M):
        if k:  # x <- F x, P <- F P F^T + Q
            xt[:] = 0.0
            T[:] = 0.0
            for i in range(n):
                for j in range(n):
                    for c in range(K):
                        xt[i, c] += Ft[i, j, c] * x[j, c]
                    for q in range(n):
                        for c in range(K):
                            T[i, q, c] += Ft[i, j, c] * P[j, q, c]
            x[:] = xt
            P[:] = Qt
            for i in range(n):
                for j in range(n):
                    for q in range(n):
                        for c in range(K):
                            P[i, j, c] += T[i, q, c] * Ft[j, q, c]
        if not ok[k]:
            continue
        HP[:] = 0.0  # H P, S = H P H^T + R, e = m - H x
        for a in range(d):
            for q in range(n):
                for j in range(n):
                    for c in range(K):
                        HP[a, j, c] += Ct[a, q, c] * P[q, j, c]
            for b in range(d):
                for c in range(K):
                    S[a, b, c] = R[k, a, b]
                for q in range(n):
                    for c in range(K):
                        S[a, b, c] += HP[a, q, c] * Ct[b, q, c]
            for c in range(K):
                Y[a, n, c] = m[k, a]
            for q in range(n):
                for c in range(K):
                    Y[a, n, c] -= Ct[a, q, c] * x[q, c]
            for j in range(n):
                for c in range(K):
                    Y[a, j, c] = HP[a, j, c]
        for j in range(d):  # Cholesky S = L L^T
            for i in range(j, d):
                for c in range(K):
                    acc[c] = S[i, j, c]
                for q in range(j):
                    for c in range(K):
                        acc[c] -= L[i, q, c] * L[j, q, c]
                for c in range(K):
                    L[i, j, c] = math.sqrt(acc[c]) if i == j else acc[c] / L[j, j, c]
        for c in range(K):
            acc[c] = 0.0  # e^T S^-1 e + log det S
        for a in range(d):  # forward: Z = L^-1 [H P | e]; e^T S^-1 e = |L^-1 e|^2
            for q in range(a):
                _sub_row(Y[a], L[a, q], Y[q])
            _div_row(Y[a], L[a, a])
            for c in range(K):
                acc[c] += Y[a, n, c] * Y[a, n, c] + 2.0 * math.log(L[a, a, c])
        for c in range(K):
            ll[c] -= 0.5 * (acc[c] + d * LOG_2PI)
        for a in range(d - 1, -1, -1):  # back: Y = L^-T Z = S^-1 [H P | e]
            for q in range(a + 1, d):
                _sub_row(Y[a], L[q, a], Y[q])
            _div_row(Y[a], L[a, a])
        for a in range(d):  # x += (H P)^T S^-1 e, P -= (H P)^T S^-1 H P
            for i in range(n):
                for c in range(K):
                    x[i, c] += HP[a, i, c] * Y[a, n, c]
                for j in range(n):
                    for c in range(K):
                        P[i, j, c] -= HP[a, i, c] * Y[a, j, c]
        for i in range(n):  # symmetric against round-off
            for j in range(i):
                for c in range(K):
                    P[i, j, c] = P[j, i, c] = 0.5 * (P[i, j, c] + P[j, i, c])


@_jit
def rts(F, vary, xf, Pf, xp, Pp, xs, Ps):
    """Rauch-Tung-Striebel smoother of K candidates from the filter's (M, K, n[, n]) states:
    F (T, K, n, n) the transition from step k to k+1, F[k] where `vary`, else F[0] (T = 1, a
    constant model).  Writes xs, Ps (M, K, n[, n])."""
    M, K, n = xf.shape
    Gt, A, D, tmp, dx = (np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n)),
                         np.zeros((n, n)), np.zeros(n))  # fmt: skip
    row = np.zeros(n)
    for c in range(K):
        xs[M - 1, c], Ps[M - 1, c] = xf[M - 1, c], Pf[M - 1, c]
        for k in range(M - 2, -1, -1):
            _mm(F[k if vary else 0, c], Pf[k, c], Gt, False)  # -> Pp^-1 F Pf = G^T
            A[:] = Pp[k + 1, c]
            _lu_solve(A, Gt)
            for i in range(n):
                dx[i] = xs[k + 1, c, i] - xp[k + 1, c, i]
                for j in range(n):
                    D[i, j] = Ps[k + 1, c, i, j] - Pp[k + 1, c, i, j]
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Gt[j, i] * dx[j]
                xs[k, c, i] = xf[k, c, i] + acc
            _mm(D, Gt, tmp, False)  # (Ps - Pp) G^T, then G of it (rows of tmp innermost)
            for i in range(n):
                row[:] = 0.0
                for q in range(n):
                    g = Gt[q, i]
                    for j in range(n):
                        row[j] += g * tmp[q, j]
                for j in range(n):
                    A[i, j] = Pf[k, c, i, j] + row[j]
            for i in range(n):
                for j in range(n):
                    Ps[k, c, i, j] = 0.5 * (A[i, j] + A[j, i])


@_jit
def varying_filter(F, b, Q, H, R, y, m0, P0, ok, xf, Pf, xp, Pp):
    """Kalman filter of a time-varying model (`linear_gaussian.TimeVarying`, one candidate):
    writes (N, n[, n]) filtered and predicted states; returns the innovation log-likelihood."""
    N, n = b.shape
    d = y.shape[1]
    x, P, tmp, tmpT, xt = m0.copy(), P0.copy(), np.zeros((n, n)), np.zeros((n, n)), np.zeros(n)
    ek, Sk = np.zeros(d), np.zeros((d, d))
    work = _work(n, d)
    ll = 0.0
    for k in range(N):
        xp[k], Pp[k] = x, P
        if ok[k]:
            ll += _update(x, P, H[k], R[k], y[k], ek, Sk, work)
        xf[k], Pf[k] = x, P
        _predict(F[k], Q[k], x, P, tmp, tmpT, xt)
        x += b[k]
    return ll


def warm_up() -> bool:
    """Compile the recursions (or load them from numba's cache) for the types
    `linear_gaussian` passes (C-contiguous float64, bool masks).  Imports no torch.  Returns
    whether numba is there."""
    if numba is None:
        return False
    z, K, n, d, M = np.zeros, 1, 2, 2, 3
    I_n, I_d = np.tile(np.eye(n), (K, 1, 1)), np.tile(np.eye(d), (M, 1, 1))
    ok = np.ones(M, dtype=np.bool_)
    st = [
        z((M, K, n)),
        np.tile(np.eye(n), (M, K, 1, 1)),
        z((M, K, n)),
        np.tile(np.eye(n), (M, K, 1, 1)),
    ]
    out = (*(a.copy() for a in st), z((M, K, d)), z((M, K, d, d)), z(K))
    constant_filter(I_n, I_n, I_n.copy(), I_n.copy(), z((M, d)), I_d, ok, *out)
    candidates_loglik(I_n, I_n, I_n.copy(), I_n.copy(), z((M, d)), I_d, ok, z(K))
    rts(I_n[None].copy(), False, *st, *(a.copy() for a in st[:2]))
    tv = (
        np.tile(np.eye(n), (M, 1, 1)),
        z((M, n)),
        np.tile(np.eye(n), (M, 1, 1)),
        np.tile(np.eye(n), (M, 1, 1)),
        I_d,
        z((M, d)),
    )
    varying_filter(*tv, z(n), np.eye(n), ok, z((M, n)), z((M, n, n)), z((M, n)), z((M, n, n)))
    return True
