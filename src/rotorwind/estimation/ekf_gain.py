"""The EKF's gain: the steady Riccati solution of Eq. (33) and its Newton-Kleinman update.

`kalman_bucy_gain` solves A P + P A^T - P C^T R^-1 C P + Q = 0 directly (scipy); the parallel
solver moves a refresh's P to its new point by Newton-Kleinman steps (`_newton_kleinman`) and
keeps each linearisation with its gain as a `_Gain`.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import solve_continuous_are

from ..errors import RotorwindError


def kalman_bucy_gain(A, C, Q, R):
    """Steady-state gain K = P C^T R^-1 with A P + P A^T - P C^T R^-1 C P + Q = 0 (Eq. 33)."""
    try:
        P = solve_continuous_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RotorwindError(f"EKF: Riccati equation has no stabilising solution ({exc})") from exc
    return P @ C.T @ np.linalg.inv(R), P


class _Gain:
    """One linearisation: A, H taken at `state` (15,), the gain K (15, 12) and P (15, 15).

    `exact`: P solves its Riccati equation to round-off (else it is one Newton step on the
    way there, good for a sweep but not for a committed sample).  `Mcl` = A_a - K C and
    `KC` = K C (15, 15) make the error system of the linearised recursion; `counts` (3,) and
    `points` are the out-of-box and total network evaluations of its Jacobian.
    """

    def __init__(self, state, Aa, K, P, exact: bool, counts, points: int):
        self.state, self.K, self.P, self.exact = state, K, P, exact
        self.fixed, self.P_inf = False, None  # a start-up gain (ekf_startup): trajectory-free
        self.lin = np.concatenate([state[:9], state[12:]])  # the refresh test's reference
        self.pww = np.diagonal(P[12:, 12:]).copy()
        self.KC = np.zeros((15, 15))
        self.KC[:, :12] = K
        self.Mcl = Aa - self.KC
        self.counts, self.points = counts, points


# A Newton-Kleinman correction below this (relative) leaves an error ~10x its square: P exact.
_NK_EXACT = 1e-7


def _newton_kleinman(Aa, Q, P, G):
    """One Newton step on A P + P A^T - P G P + Q = 0 for E problems at once.

    Aa, Q, P (E, 15, 15), G (15, 15).  The correction solves the Lyapunov equation
    A_cl dP + dP A_cl^T = -residual(P), A_cl = A - P G, by an eigendecomposition of A_cl
    (batched; the filter's closed loop is diagonalisable with well-conditioned eigenvectors,
    and an inexact solve only slows the iteration, whose fixed point is the residual's zero).
    Returns (P + dP, its relative size (E,), A_cl stable at the start (E,) bool).
    """
    res = Aa @ P + P @ Aa.swapaxes(-1, -2) - P @ G @ P + Q
    lam, V = np.linalg.eig(Aa - P @ G)
    Vi = np.linalg.inv(V)
    Y = -(Vi @ res @ Vi.swapaxes(-1, -2)) / (lam[..., :, None] + lam[..., None, :])
    dP = (V @ Y @ V.swapaxes(-1, -2)).real
    dP = (dP + dP.swapaxes(-1, -2)) / 2
    P1 = P + dP
    # Relative to the standard deviations: |dP_ij| / sqrt(P_ii P_jj), a covariance's scale
    # (the position variances are 10^4 times the wind's; max |dP| / max |P| would hide the
    # wind block's error).
    sd = np.sqrt(np.abs(np.diagonal(P1, axis1=-2, axis2=-1)))
    rel = (np.abs(dP) / (sd[..., :, None] * sd[..., None, :])).max((-1, -2))
    return P1, rel, lam.real.max(-1) < 0
