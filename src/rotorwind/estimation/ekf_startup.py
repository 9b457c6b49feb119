"""The EKF's start-up: time-varying gains from the Riccati differential equation (issue 11).

The paper's filter uses the steady gain from t = 0, designed at the first measurement with zero
wind.  That gain is what the filter settles to, not what it should do while its wind estimate
is still the arbitrary w_e(0) = 0: with the tuned (small) wind process noise the steady wind
gain is small, and where the wind is weakly observable (the side wind at 20 m/s: dp/dv_g
~ 0) the estimate then needs tens of seconds to leave zero (window-mean v_g error -0.20 m/s on
the envelope's level 20 m/s flight, -0.25 +- 0.03 over 8 seeds).  The Kalman-Bucy filter
proper starts from a prior P_0 and follows

    P' = A_a P + P A_a^T - P C^T R^-1 C P + Q_a,    K(t) = P(t) C^T R^-1,

which tends to the steady solution.  Here P_0 = blockdiag(sigma_z^2 (x_e(0) = the first
measurement; 0 when it is the true state), sigma_w0^2 I) and A_a, Q_a are those of the
initial design (the point the paper's first gain is designed at).  The system is linear and
time-invariant, so P has a closed form about the steady solution P_inf (`_ClosedForm`), exact
at the log's samples; scipy's LSODA integrates it where that form fails.  The filter takes a
new gain whenever a wind standard deviation has
moved `threshold` (the refresh threshold, 5 %) from the one in force: a handful of gains,
densest at the start.  The start-up ends at the first sample where every wind standard
deviation is within `threshold` of the steady one; there the filter takes a normal refresh
(the steady gain at its estimate then), and the paper's refresh rule runs from there on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.integrate import solve_ivp
from scipy.linalg import expm

from ..errors import RotorwindError


@dataclass
class Startup:
    """One flight's start-up: gains (K (15, 12), P (15, 15)) taking over at `nodes` (absolute
    samples, nodes[0] = 0), and `end`, the sample of the first steady refresh (0: none, the
    paper's filter); `p_inf` the steady P of the initial design (a warm start there)."""

    nodes: list
    gains: list
    end: int
    p_inf: np.ndarray | None = None

    @property
    def active(self) -> bool:
        return self.end > 0


def _rde(Aa, G, Q, P0, times):
    """P (len(times), 15, 15) of the Riccati differential equation from P0 (15, 15) at P0's
    time times[0] (scipy's LSODA: stiff at the start, 2 P G ~ 2 / dt and more where the wind is
    well observed, and smooth after).  One flight per call: stacked flights would make
    LSODA's finite-difference Jacobian grow as the square of their number."""

    def rhs(_, p):
        P = p.reshape(15, 15)
        return (Aa @ P + P @ Aa.T - P @ G @ P + Q).ravel()

    span = (float(times[0]), float(times[-1]))
    sol = solve_ivp(rhs, span, P0.ravel(), t_eval=times, method="LSODA", rtol=RTOL, atol=ATOL)
    if not sol.success or not np.isfinite(sol.y).all():
        raise RotorwindError(
            f"EKF start-up: the Riccati differential equation failed ({sol.message})"
        )
    P = sol.y.T.reshape(len(times), 15, 15)
    return (P + P.swapaxes(-1, -2)) / 2


RTOL, ATOL = 1e-9, 1e-16  # LSODA's tolerances (the smallest variances are ~1e-9, rates^2)
CHUNK = 100  # samples per ODE call: the start-up is checked sample by sample


def startup_schedule(Aa, Q, P_inf, P0, C, R, dt, n_samples, threshold):
    """Start-ups of E flights: Aa, Q, P_inf, P0 (E, 15, 15) of each flight's initial design;
    C (12, 15), R (12, 12); the log's dt [s] and length.  Returns a list of `Startup`."""
    Rinv = np.linalg.inv(R)
    G, gain_of = C.T @ Rinv @ C, C.T @ Rinv  # K = P C^T R^-1
    return [
        _startup(Aa[e], Q[e], P_inf[e], P0[e], G, gain_of, dt, n_samples, threshold)
        for e in range(len(Aa))
    ]


class _ClosedForm:
    """P at successive samples from the closed form of the Riccati differential equation.

    With X = P - P_inf and A_cl = A_a - P_inf G (stable: P_inf is the stabilising steady
    solution), X' = A_cl X + X A_cl^T - X G X, whose solution is

        X(t) = E(t) X_0 (I + W(t) X_0)^-1 E(t)^T,  E(t) = e^(A_cl t),
        W(t) = int_0^t E(s)^T G E(s) ds

    (differentiate: the middle factor's derivative gives -X G X).  E(dt) and W(dt) come from
    one matrix exponential (Van Loan's block form), and at the samples W(t + dt) = W(t) +
    E(t)^T W(dt) E(t).  A few 15 x 15 products a sample (LSODA on the 225 entries took
    ~1,400 right-hand-side calls on a 6 s start-up, 0.11-0.18 s, docs/profile.md)."""

    def __init__(self, Aa, G, P0, P_inf, dt):
        Acl = Aa - P_inf @ G
        blk = np.zeros((30, 30))
        blk[:15, :15], blk[:15, 15:], blk[15:, 15:] = -Acl.T, G, Acl
        F = expm(blk * dt)
        self.E, self.P_inf, self.X0 = F[15:, 15:], P_inf, P0 - P_inf
        self.W1 = self.E.T @ F[:15, 15:]
        self.En, self.Wn = np.eye(15), np.zeros((15, 15))  # at the last sample given

    def next(self, m: int):
        """The next m samples: their wind standard deviations (m, 3) and (E, W) (m, 15, 15)
        for `P` at any of them.  Only the wind rows of X are formed at every sample (the
        test reads the wind variances; P in full is needed at the few gain switches):
        diag(E_w M^-1 X_0 E_w^T) with M = I + X_0 W and E_w = E's wind rows, from one
        three-column solve with M^T = I + W X_0 (torch's batched LU: ~2.5x numpy's here)."""
        E, W = np.empty((m, 15, 15)), np.empty((m, 15, 15))
        for k in range(m):
            self.Wn = self.Wn + self.En.T @ self.W1 @ self.En
            self.En = self.En @ self.E
            E[k], W[k] = self.En, self.Wn
        Ew_T = E[:, 12:].swapaxes(-1, -2)  # (m, 15, 3)
        Mt = torch.from_numpy(np.eye(15) + W @ self.X0)
        Bt = torch.linalg.solve(Mt, torch.from_numpy(np.ascontiguousarray(Ew_T))).numpy()
        var = np.diagonal(self.P_inf)[12:] + ((self.X0 @ Ew_T) * Bt).sum(-2)
        return np.sqrt(np.abs(var)), E, W

    def P(self, E, W) -> np.ndarray:
        """P (15, 15) at the sample of E = E(t), W = W(t)."""
        Y = np.linalg.solve(np.eye(15) + self.X0 @ W, self.X0)
        P = self.P_inf + E @ Y @ E.T
        return (P + P.T) / 2


def _startup(Aa, Q, P_inf, P0, G, gain_of, dt, n_samples, threshold) -> Startup:
    """One flight's `Startup` (see `startup_schedule`)."""
    sd_inf = np.sqrt(np.diag(P_inf)[12:])
    out = Startup([0], [(P0 @ gain_of, P0.copy())], n_samples, P_inf)
    sd_last, P, n0 = np.sqrt(np.diag(P0)[12:]), P0, 0
    exact = _ClosedForm(Aa, G, P0, P_inf, dt)
    while n0 < n_samples - 1:
        n1 = min(n0 + CHUNK, n_samples - 1)
        step = None if exact is None else _closed_chunk(exact, n1 - n0)
        if step is None:  # the closed form failed (singular or overflowing): integrate instead
            exact, step = None, _integrated_chunk(Aa, G, Q, P, dt * np.arange(n0, n1 + 1))
        sd, P_at = step
        for k in range(n1 - n0):
            if np.max(np.abs(sd[k] / sd_inf - 1.0)) < threshold:
                out.end = n0 + k + 1  # the first steady refresh
                return out
            if np.max(np.abs(sd[k] / sd_last - 1.0)) > threshold:
                Pk = P_at(k)
                out.nodes.append(n0 + k + 1)
                out.gains.append((Pk @ gain_of, Pk.copy()))
                sd_last = sd[k]
        P, n0 = P_at(n1 - n0 - 1), n1
    return out  # a flight shorter than its start-up: end = n_samples, no steady refresh


def _closed_chunk(exact: _ClosedForm, m: int):
    """(wind sds (m, 3), P at index k) of the next m samples by the closed form; None where it
    raises a linear-algebra error or gives non-finite values."""
    try:
        with np.errstate(all="ignore"):
            sd, E, W = exact.next(m)
    except (np.linalg.LinAlgError, RuntimeError):  # torch's solver raises RuntimeError
        return None
    if not (np.isfinite(sd).all() and np.isfinite(W).all()):
        return None
    return sd, lambda k: exact.P(E[k], W[k])


def _integrated_chunk(Aa, G, Q, P, times):
    """(wind sds, P at index k) at times[1:] by LSODA from P at times[0]."""
    Ps = _rde(Aa, G, Q, P, times)[1:]
    return np.sqrt(np.abs(np.diagonal(Ps, axis1=-2, axis2=-1)[:, 12:])), lambda k: Ps[k]
