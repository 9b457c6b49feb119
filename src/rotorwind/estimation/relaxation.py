"""Newton waveform relaxation of an extended Kalman-Bucy filter's RK4 recursion.

The window machinery of the parallel solvers of both EKFs: `ekf_parallel._Relaxation` (gains
refreshed along the trajectory) and `ekf_scheduled_solvers._ScheduledRelaxation` (gains looked up
in a table).
A sweep evaluates Eq. (35) at every RK4 stage point of a window sliding along the flight (one
batched model call), measures how far the stored points are from RK4 with those slopes, and
moves them by the solution of the recursion linearised about them: an affine chain
d_n+1 = Phi_n d_n + c_n.  The leading samples that no longer change are committed and the
window slides on; where the sweeps stall it takes sequential steps.  What the subclasses
supply is how the gains come about (`_linearise`, `_solve`), which committed samples they
support (`_settle`), what a committed sample reports (`_record`) and a sequential step
(`_steps`).
"""

from __future__ import annotations

import numpy as np
import torch

from .base import Batch
from .ekf_kernel import RK4_NODES, rk4_residuals, stage_slopes
from .ekf_model import stage_controls
from .vt_kernel import numba


class _EnvelopeTap:
    """Stands in for the network model's envelope counter while the relaxation evaluates it.

    The sweeps evaluate every stage point several times; the counter must see each point of
    the final trajectory once, as in the sequential filter.  The tap keeps the per-point
    out-of-box masks of the latest call; `add` passes on the part that is kept.
    """

    NAMES = ("alpha", "k", "gamma")

    def __init__(self, model):
        self.loads = model.loads
        self.counter = getattr(model.loads, "envelope", None)
        self.masks = None

    def update(self, alpha, k, gamma):
        box = self.counter.box
        self.masks = np.stack(
            [
                ((v < box[n][0]) | (v > box[n][1])).detach().numpy()
                for n, v in zip(self.NAMES, (alpha, k, gamma), strict=True)
            ],
            -1,
        )

    def call(self, fn, *args):
        """fn(*args) with the tap in place of the counter; returns (result, masks (..., 3))."""
        if self.counter is None:
            return fn(*args), None
        self.loads.envelope = self
        try:
            out = fn(*args)
        finally:
            self.loads.envelope = self.counter
        return out, self.masks

    def add(self, counts, points: int):
        """Count `points` evaluations with out-of-box counts (3,) on the real counter."""
        if self.counter is None:
            return
        self.counter.total += int(points)
        for n, c in zip(self.NAMES, counts, strict=True):
            self.counter.outside[n] += int(c)


def _scaled(delta, ref):
    """|delta| / max(1, |ref|): absolute change for small states, relative for positions."""
    return np.abs(delta) / np.maximum(1.0, np.abs(ref))


class WindowRelaxation:
    """Newton waveform relaxation of the filter's RK4 recursion on a sliding window.

    Per flight b, the window holds nodes G[b] (W+1, 15) (node 0 = the committed state at sample
    front[b]) and stage points T[b] (W, 3, 15) (RK4 stages 2-4 of each step) from the previous
    sweep.  Arrays are (B, W, ...) over flights and window steps; indices into the window are
    relative to the flight's front.  s0 (B, 15): the augmented state at sample 0.
    """

    def __init__(self, flt, b: Batch, z, u, s0):
        self.flt, self.cfg, self.dt, self.t = flt, flt.cfg, b.dt, b.t
        B, N = b.valid.shape
        # The window's arrays are (B, W, 15, 15) a few times over: cap B * W for big batches.
        W = self.W = max(1, min(self.cfg.window, N - 1, max(16, 8192 // B)))
        self.B, self.N = B, N
        # Padded past the end (last sample repeated) so every window gathers W + 1 samples;
        # steps past N - 1 are integrated but never committed.
        pad = np.arange(N + W + 1).clip(max=N - 1)
        self.z = z.numpy()[:, pad]
        self.u = u.numpy()[:, pad]
        self.ok = b.valid.numpy()[:, pad].astype(np.float64)
        self.bi = np.arange(B)[:, None]
        self.tap = _EnvelopeTap(flt.model)
        self.kernel = flt.rhs_kernel()  # the compiled f_NN, or None (torch)
        self.front = np.zeros(B, dtype=int)
        self.stall = np.zeros(B, dtype=int)  # sweeps since the flight's last commit
        self.burst = np.ones(B, dtype=int)  # sequential steps the next stall will take
        self.sweeps = self.direct_steps = 0
        self.G = np.zeros((B, W + 1, 15))
        self.T = np.zeros((B, W, 3, 15))
        self.G[:, 0] = s0
        self.chg = np.full((B, W + 1), np.inf)  # each node's change in the last sweep
        self.age = np.zeros((B, W + 1), dtype=int)  # sweeps each node has been through
        self.swept = 0  # sum of the committed nodes' ages
        for i in range(B):
            self._guess(i, 0)

    # -- what the subclasses supply ------------------------------------------------------------
    def _linearise(self):
        """(K (B, W, 15, 12): the gain of each window step, plan: what `_solve` and
        `_settle` need of this sweep's gains)."""
        raise NotImplementedError

    def _solve(self, plan, oks, rho):
        """Deviations (d (B, W+1, 15) of the nodes, d_0 = 0; (B, W, 4, 15) of the stage
        points) that solve the recursion linearised about the stored points, rho its
        residuals there."""
        raise NotImplementedError

    def _settle(self, i, c, plan):
        """(c', refreshes): the part of flight i's c converged steps that this sweep's gains
        support, and what `_record` needs of them.  By default all of it."""
        return c, None

    def _record(self, i, c, refreshes):
        """Outputs of flight i's samples front+1 .. front+c, from window nodes 1 .. c."""
        raise NotImplementedError

    def _steps(self, i, m, rhs):
        """Window nodes 1 .. m of flight i by the sequential recursion from its front, with
        rhs in place of the model's; returns what `_record` needs of them."""
        raise NotImplementedError

    # -- pieces --------------------------------------------------------------------------------
    def _guess(self, i, k):
        """Fresh guesses for flight i's window nodes past k (and the steps into them): the
        measurement for x (the filter tracks it to within the noise), the last wind for w."""
        zn = self.z[i, self.front[i] + k + 1 : self.front[i] + self.W + 1]
        self.chg[i, k + 1 :] = np.inf
        self.age[i, k + 1 :] = 0
        self.G[i, k + 1 :, :12] = zn
        self.G[i, k + 1 :, 12:] = self.G[i, k, 12:]
        mid = (self.G[i, k:-1] + self.G[i, k + 1 :]) / 2
        self.T[i, k:, 0] = mid
        self.T[i, k:, 1] = mid
        self.T[i, k:, 2] = self.G[i, k + 1 :]

    def _inputs(self):
        """Measurements zs (B, W, 4, 12), innovation masks oks (B, W, 4) and controls
        us (B, W, 4, 4) at the RK4 stages of every window step, as the sequential filter
        takes them: z and validity at the ends, their mean and product at the midpoint, the
        controls by `ekf_model.stage_controls`."""
        idx = self.front[:, None] + np.arange(self.W + 1)
        zn, okn = self.z[self.bi, idx], self.ok[self.bi, idx]
        z0, z1, ok0, ok1 = zn[:, :-1], zn[:, 1:], okn[:, :-1], okn[:, 1:]
        zm, okm = (z0 + z1) / 2, ok0 * ok1
        zs = np.stack([z0, zm, zm, z1], 2)
        oks = np.stack([ok0, okm, okm, ok1], 2)
        un = self.u[self.bi, idx]
        u0, um, u1 = stage_controls(un[:, :-1], un[:, 1:], self.cfg.control_interpolation)
        us = np.stack([u0, um, um, u1], 2)
        return zs, oks, us

    def _deriv(self, S, K, zs, us, oks):
        """Eq. (35) at stage points S (B, W, 4, 15): f_NN (one model call) plus K (z - x)."""
        if self.kernel is not None:  # the compiled f_NN: same values, no torch overhead
            f, masks = self.kernel.rhs(S[..., :12], us, S[..., 12:])
            masks = masks if self.tap.counter is not None else None
        else:
            St = torch.from_numpy(S)
            f, masks = self.tap.call(
                self.flt.model.rhs, St[..., :12], torch.from_numpy(us), St[..., 12:]
            )
            f = f.numpy()
        if numba is not None:  # the same sums compiled (ekf_kernel.stage_slopes)
            D = np.empty(S.shape)
            stage_slopes(f, K, zs, S, oks, float(self.flt.wind_decay), D)
            return D, masks
        D = np.einsum("bnij,bnsj->bnsi", K, (zs - S[..., :12]) * oks[..., None])
        D[..., :12] += f
        D[..., 12:] -= self.flt.wind_decay * S[..., 12:]
        return D, masks

    def _residuals(self, D):
        """rho (B, W, 4, 15): how far the stored points are from RK4 with the slopes D at
        them: stage k+1 should be s_n + a_k dt D_k, the next node s_n + dt/6 (D1 + 2 D2 +
        2 D3 + D4).  Zero at convergence."""
        G, T, dt = self.G, self.T, self.dt
        rho = np.empty((self.B, self.W, 4, 15))
        if numba is not None:
            rk4_residuals(G, T, D, float(dt), rho)
            return rho
        for k, a in enumerate(RK4_NODES):
            rho[:, :, k] = G[:, :-1] + a * dt * D[:, :, k] - T[:, :, k]
        incr = D[:, :, 0] + 2 * D[:, :, 1] + 2 * D[:, :, 2] + D[:, :, 3]
        rho[:, :, 3] = G[:, :-1] + dt / 6 * incr - G[:, 1:]
        return rho

    # -- one sweep -----------------------------------------------------------------------------
    def sweep(self):
        """One Newton sweep over every flight's window, then commit what converged."""
        zs, oks, us = self._inputs()
        K, plan = self._linearise()
        S = np.concatenate([self.G[:, :-1, None], self.T], 2)  # (B, W, 4, 15) stage points
        D, masks = self._deriv(S, K, zs, us, oks)
        d, dst = self._solve(plan, oks, self._residuals(D))
        change = self._update(d, dst)
        self._restart_non_finite()
        self._commit(change, masks, plan)

    def _update(self, d, dst):
        """Move the stored points by the deviations; returns each step's largest (scaled)
        change of its stage points and end node (B, W)."""
        self.G[:, 1:] += d[:, 1:]
        self.T += dst[:, :, 1:]
        change = np.maximum(
            _scaled(d[:, 1:], self.G[:, 1:]).max(-1),
            _scaled(dst[:, :, 1:], self.T).max((-1, -2)),
        )
        self.chg[:, 1:] = np.where(np.isfinite(change), change, np.inf)
        self.age += 1
        self.sweeps += 1
        return change

    def _restart_non_finite(self):
        """A sweep that overshot to inf/nan would stay there: guess those nodes afresh."""
        finite = np.isfinite(self.G[:, 1:]).all(-1) & np.isfinite(self.T).all((-1, -2))
        for i in np.flatnonzero(~finite.all(1)):
            self._guess(i, int(np.argmin(finite[i])))

    # -- commit --------------------------------------------------------------------------------
    def _commit(self, change, masks, plan):
        """Fix each flight's leading converged samples and slide its window past them."""
        for i in range(self.B):
            n_eff = min(self.W, self.N - 1 - self.front[i])
            if n_eff == 0:
                continue
            bad = ~(change[i, :n_eff] < self.cfg.tol)
            c = int(np.argmax(bad)) if bad.any() else n_eff
            c, refreshes = self._settle(i, c, plan)
            if c > 0:
                self._take(i, c, refreshes, masks)
            # Where the linearisation does not carry (a long dropout that lets the prediction
            # run away, say) sweeps commit next to nothing: step on sequentially then, in
            # bursts that grow while that lasts.
            if c >= max(1, self.W // 64):
                self.stall[i], self.burst[i] = 0, 1
                continue
            self.stall[i] += 1
            if self.stall[i] >= self.cfg.max_sweeps:
                self._direct(i, self.burst[i])
                self.stall[i], self.burst[i] = 0, min(2 * self.burst[i], 64)

    def _take(self, i, c, refreshes, masks=None):
        """Commit window nodes 1 .. c of flight i and slide its window past them; masks: the
        sweep's out-of-box masks (B, W, 4, 3) of the stage points, None if not counted."""
        self.swept += int(self.age[i, 1 : c + 1].sum())
        if masks is not None:
            self.tap.add(masks[i, :c].sum((0, 1)), 4 * c)
        self._record(i, c, refreshes)
        self.front[i] += c
        self._slide(i, c)

    def _direct(self, i, m):
        """m steps of flight i by the sequential recursion itself, committed at once."""
        m = min(m, self.N - 1 - self.front[i], self.W)
        counts = np.zeros(3)

        def rhs(*args):
            """The model's rhs, its out-of-box points counted (each is kept)."""
            out, masks = self.tap.call(self.flt.model.rhs, *args)
            if masks is not None:
                counts[:] += masks.reshape(-1, 3).sum(0)
            return out

        refreshes = self._steps(i, m, rhs)
        self.tap.add(counts, 4 * m)
        self.direct_steps += m
        self._take(i, m, refreshes)

    def _slide(self, i, c):
        """Shift flight i's window by its c committed samples; guess the new tail."""
        W = self.W
        self.chg[i, : W + 1 - c] = self.chg[i, c:].copy()
        self.age[i, : W + 1 - c] = self.age[i, c:].copy()
        self.G[i, : W + 1 - c] = self.G[i, c:].copy()
        self.T[i, : W - c] = self.T[i, c:].copy()
        self._guess(i, W - c)

    def run(self):
        # A far-off guess can overflow in a sweep; that is handled (_restart_non_finite).
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            while (self.front < self.N - 1).any():
                self.sweep()

    def info(self, **extra) -> dict:
        """The solver's diagnostics, a subclass's `extra` before the direct step count."""
        return {
            "solver": "parallel",
            "window": self.W,
            "sweeps": self.sweeps,
            "sweeps_per_sample": self.swept / max(1, self.B * (self.N - 1)),
            **extra,
            "direct_steps": int(self.direct_steps),
        }
