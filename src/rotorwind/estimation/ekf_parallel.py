"""The EKF's parallel solver: Newton waveform relaxation on a sliding window (see `ekf`).

`_Relaxation` adds the refreshes and their gains to the shared window machinery
(`relaxation.WindowRelaxation`, whose `affine_sweep` is the linearised recursion).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import torch

from ..errors import RotorwindError
from . import ekf_model
from .base import Batch
from .ekf_gain import _NK_EXACT, _Gain, _newton_kleinman
from .ekf_kernel import solve_window
from .ekf_refresh import _refresh_nodes
from .ekf_sequential import _initial_state
from .relaxation import WindowRelaxation, _scaled

if TYPE_CHECKING:  # the filter owns its solver; only the annotation refers back
    from .ekf import KalmanBucyFilter


def _startup_gains(st, initial: _Gain) -> dict:
    """Absolute sample -> the fixed _Gain of each start-up switch (A_a of the initial design;
    `P_inf`, its steady P, the warm start of the first refresh after it)."""
    out = {}
    for n, (K, P) in zip(st.nodes, st.gains, strict=True):
        g = _Gain(initial.state, initial.Mcl + initial.KC, K, P, True, np.zeros(3), 0)
        g.fixed, g.P_inf = True, initial.P
        out[n] = g
    return out


class _Plan(NamedTuple):
    """A sweep's gains: the refreshes it found (window nodes per flight), the gains in force
    (per flight, segment 0 = the front's) and their error systems, and each step's segment."""

    events: list
    gains: list
    Mcl_all: np.ndarray  # (S, 15, 15) over all flights' segments
    KC_all: np.ndarray
    gseg: np.ndarray  # (B, W) each step's segment, into Mcl_all


class _Relaxation(WindowRelaxation):
    """The window relaxation (`relaxation.WindowRelaxation`) with the gains refreshed where the
    trajectory of the sweep refreshes; their refreshes and gains must agree with the final
    trajectory's before a sample is committed."""

    def __init__(self, flt: KalmanBucyFilter, b: Batch, z, u, scales, starts):
        B, N = b.valid.shape
        s0 = np.concatenate([_initial_state(b, z).numpy(), np.zeros((B, 3))], 1)
        super().__init__(flt, b, z, u, s0)
        self.scales = scales
        self.G_R = flt.C.T @ np.linalg.inv(flt.R) @ flt.C  # C^T R^-1 C of the Riccati equation
        self.cache = [{} for _ in range(B)]  # absolute sample -> _Gain of a refresh there
        self.wind = np.zeros((B, N, 3))
        self.pvar = np.zeros((B, N, 3))
        self.innov = np.zeros((B, N))
        self.refreshes = np.zeros(B, dtype=int)
        self.newton_steps = self.riccati_solves = 0
        # The initial design (not a refresh); with a start-up, its first gain stands in
        self.gain = [self._exact_gain(s, c) for s, c in zip(s0, self.u[:, 0], strict=True)]
        for g in self.gain:
            self.tap.add(g.counts, g.points)
        self.startup = [_startup_gains(st, g) for st, g in zip(starts, self.gain, strict=True)]
        self.ends = np.array([st.end if st.active else 0 for st in starts])
        for i, st in enumerate(self.startup):
            self.gain[i] = st.get(0, self.gain[i])
            self.pvar[i, 0] = self.gain[i].pww

    # -- gains ---------------------------------------------------------------------------------
    def _gains(self, states, controls, warm=None, exact=False):
        """_Gain at E points (states (E, 15), controls (E, 4)), None where there is none.

        Jacobians in one batched call.  P by Newton-Kleinman steps from warm (E, 15, 15):
        the sweeps move a refresh point a little each time, so its last P is a close start
        and one step per sweep keeps up with it.  With `exact` (or no warm start) the steps
        go on to convergence and the Riccati solver takes the rest.  An unconverged guess
        can be far off (non-finite Jacobian, no stabilising start): its gain is None."""
        flt = self.flt
        x = torch.from_numpy(np.ascontiguousarray(states[:, :12]))
        w = torch.from_numpy(np.ascontiguousarray(states[:, 12:]))
        u = torch.from_numpy(np.ascontiguousarray(controls))
        (A, H), masks = self.tap.call(flt._jacobians_many, x, u, w)
        speed = flt.design_speed(x, w)
        Aa, Q = flt.augmented(A, H), flt.process_noise(H, speed)
        E = len(states)
        P = np.zeros((E, 15, 15))
        ok = np.isfinite(Aa).all((-1, -2))
        done = np.zeros(E, dtype=bool)  # P converged
        if warm is None:
            ok[:] = False
        else:
            P[:] = warm
            for _ in range(4 if exact else 1):
                rows = np.flatnonzero(ok & ~done)
                if not rows.size:
                    break
                try:
                    P[rows], rel, stable = _newton_kleinman(Aa[rows], Q[rows], P[rows], self.G_R)
                except np.linalg.LinAlgError:  # an eigensolver failure: leave it to the solver
                    rel, stable = np.full(len(rows), np.inf), np.zeros(len(rows), dtype=bool)
                ok[rows] = stable & np.isfinite(rel) & (rel < 0.5)
                done[rows] = ok[rows] & (rel < _NK_EXACT)
                self.newton_steps += int(ok[rows].sum())
        K = P @ flt.C.T @ np.linalg.inv(flt.R)
        per = 12 if self.cfg.jacobian == "autograd" else 30
        out = []
        for e in range(E):
            if (exact or warm is None) and not done[e] and np.isfinite(Aa[e]).all():
                try:
                    K[e], P[e] = flt.gain(A[e], H[e], speed[e])
                except RotorwindError:
                    out.append(None)
                    continue
                self.riccati_solves += 1
                ok[e] = done[e] = True
            if not ok[e]:
                out.append(None)
                continue
            counts = masks[e].sum(0) if masks is not None else np.zeros(3)
            out.append(_Gain(states[e].copy(), Aa[e], K[e], P[e], done[e], counts, per))
        return out

    def _exact_gain(self, state, control, warm=None):
        """The converged gain at one point (warm P (15, 15): a start for Newton's method)."""
        (g,) = self._gains(state[None], control[None], None if warm is None else warm[None], True)
        if g is None:
            raise RotorwindError(
                "EKF: no stabilising Riccati solution (or a non-finite Jacobian) at the "
                f"estimate {np.array2string(state, precision=3)}"
            )
        return g

    def _events(self, i, G, last=None):
        """Window nodes 1 .. last (default: the flight's remaining ones) that refresh: the
        start-up's gain switches and its end (a refresh at that node's point), then the
        refresh rule's from there."""
        f = self.front[i]
        n_eff = min(self.W, self.N - 1 - f) if last is None else last
        end = self.ends[i] - f  # window node of the start-up's end (<= 0: behind the front)
        fixed = [a - f for a in self.startup[i] if f < a <= f + n_eff]
        if end > n_eff:
            return fixed
        first, lin = (end + 1, G[end]) if end >= 1 else (1, None)
        lin = self.gain[i].lin if lin is None else np.concatenate([lin[:9], lin[12:]])
        if end >= 1:
            fixed.append(end)
        pts = np.concatenate([G[first : n_eff + 1, :9], G[first : n_eff + 1, 12:]], 1)
        ev = _refresh_nodes(pts, lin, self.scales, self.cfg.refresh_threshold)
        return fixed + [e + first for e in ev]

    def _fresh(self, g, state, slack=1.0):
        """Whether gain g (or None) was taken at `state`, to slack * tol."""
        return g is not None and _scaled(g.state - state, state).max() <= slack * self.cfg.tol

    def _segment_gains(self):
        """Refreshes of the current trajectory and the gain in force at each window step.

        Returns (events per flight, gains per flight (segment 0 = the front's), segment of
        each step (B, W)).  The gain of every refresh whose point moved, or whose P is not
        converged yet, gets one Newton-Kleinman step at the new point (all in one batch);
        the first one starts from the previous refresh's P.  At nodes not swept yet (a raw
        guess, whose refreshes are mostly noise) or where the step fails, the last gain
        stands in; such a refresh is not committed before its gain is settled."""
        events, need = [], []
        for i in range(self.B):
            ev = self._events(i, self.G[i])
            events.append(ev)
            g0 = self.gain[i]
            warm = g0.P_inf if g0.fixed else g0.P
            for e in ev:
                a, state = self.front[i] + e, self.G[i, e]
                if a in self.startup[i]:  # fixed: the initial design's, whatever the trajectory
                    self.cache[i][a] = self.startup[i][a]
                    warm = self.startup[i][a].P_inf
                    continue
                g = self.cache[i].get(a)
                settled = self._fresh(g, state) and g.exact
                if not settled and np.isfinite(self.chg[i, e]):
                    need.append((i, a, state, warm if g is None else g.P))
                warm = warm if g is None else g.P
        if need:
            states = np.stack([n[2] for n in need])
            controls = np.stack([self.u[i, a] for i, a, _, _ in need])
            warm = np.stack([n[3] for n in need])
            new = self._gains(states, controls, warm)
            for (i, a, _, _), g in zip(need, new, strict=True):
                if g is not None:
                    self.cache[i][a] = g
        gains, seg = [], np.zeros((self.B, self.W), dtype=int)
        for i, ev in enumerate(events):
            row = [self.gain[i]]
            for e in ev:
                g = self.cache[i].get(self.front[i] + e)
                row.append(g if g is not None else row[-1])
            gains.append(row)
            seg[i] = np.searchsorted(np.asarray(ev, dtype=int), np.arange(self.W), side="right")
        return events, gains, seg

    # -- the sweep's linearisation -------------------------------------------------------------
    def _linearise(self):
        """The gain of each step from the refreshes of the current trajectory (the settled
        ones, or a Newton step on the way there), and each step's error system."""
        events, gains, seg = self._segment_gains()
        flat = [g for row in gains for g in row]
        gseg = seg + np.cumsum([0] + [len(r) for r in gains[:-1]])[:, None]  # into flat
        Mcl_all = np.stack([g.Mcl for g in flat])
        KC_all = np.stack([g.KC for g in flat])
        K = KC_all[:, :, :12][gseg]  # K C = [K 0]
        return K, _Plan(events, gains, Mcl_all, KC_all, gseg)

    def _solve(self, plan, oks, rho):
        """The linearised recursion's deviations from the stored points
        (`relaxation.affine_sweep`: each step with its segment's gain)."""
        return solve_window(plan.Mcl_all, plan.KC_all, plan.gseg, oks, rho, self.dt)

    # -- commit --------------------------------------------------------------------------------
    def _settle(self, i, c, plan):
        """Shorten a converged prefix of c steps to what the sweep's refreshes support.

        The refreshes of the updated trajectory must be those the sweep used (plan: its
        window nodes and gains, gains[0] the front's), each with a settled gain taken at
        its refresh point.  At the first one that differs the prefix stops (the steps before
        it do not depend on it); a refresh there gets its gain when committed.  Returns
        (c, [(window node, gain or None to take)] of the refreshes in the prefix)."""
        gains = plan.gains[i]
        old = [e for e in plan.events[i] if e <= c]
        new = self._events(i, self.G[i], last=c)
        chosen = []
        for j in range(max(len(old), len(new))):
            e_old = old[j] if j < len(old) else None
            e_new = new[j] if j < len(new) else None
            if e_old != e_new:  # a refresh moved, appeared or went
                c = min(e for e in (e_old, e_new) if e is not None)
                if e_new == c:
                    chosen.append((c, None))
                break
            g = gains[j + 1]
            # Taken at the point before the sweep, which moved < tol since.
            if self.cache[i].get(self.front[i] + e_new) is not g or not (
                g.exact and (g.fixed or self._fresh(g, self.G[i, e_new], slack=2.0))
            ):
                c = e_new
                chosen.append((c, None))
                break
            chosen.append((e_new, g))
        return c, chosen

    def _record(self, i, c, refreshes):
        """Outputs of samples front+1 .. front+c; refreshes [(window node, gain or None)]."""
        f0 = self.front[i]
        G = self.G[i, 1 : c + 1]
        rows = slice(f0 + 1, f0 + c + 1)
        self.wind[i, rows] = G[:, 12:]
        e = (self.z[i, rows] - G[:, :12]) * self.ok[i, rows, None]
        self.innov[i, rows] = np.sqrt((e * e).sum(-1))
        # pvar of sample n comes from the gain in force before n's own refresh (step n - 1).
        gain, lo = self.gain[i], 0
        for e, g in refreshes:
            self.pvar[i, f0 + lo + 1 : f0 + e + 1] = gain.pww
            if g is None:  # a refresh the sweep did not foresee or settle, at the commit point
                cached = self.cache[i].get(f0 + e)
                warm = gain.P_inf if gain.fixed else gain.P
                warm = warm if cached is None else cached.P
                g = self._exact_gain(self.G[i, e], self.u[i, f0 + e], warm)
            self.tap.add(g.counts, g.points)
            gain, lo = g, e
        self.pvar[i, f0 + lo + 1 : f0 + c + 1] = gain.pww
        self.refreshes[i] += sum(f0 + e not in self.startup[i] for e, _ in refreshes)
        self.gain[i] = gain
        self.cache[i] = {a: g for a, g in self.cache[i].items() if a > f0 + c}

    def _steps(self, i, m, rhs):
        """m steps of flight i by the sequential recursion itself (RK4 from the front, one
        model call per stage, the refresh test at every node); returns their refreshes."""
        flt, dt, f0 = self.flt, self.dt, self.front[i]
        s, gain, refreshes = self.G[i, 0].copy(), self.gain[i], []

        def slope(v, uu, z, ok):
            """Eq. (35) at v (15,) with controls uu, measurement z and its weight ok."""
            vt = torch.from_numpy(v)
            f = rhs(vt[:12], torch.from_numpy(uu), vt[12:])
            out = gain.K @ ((z - v[:12]) * ok)
            out[:12] += f.numpy()
            out[12:] -= flt.wind_decay * v[12:]
            return out

        for n in range(m):
            a = f0 + n
            z0, z1, ok0, ok1 = self.z[i, a], self.z[i, a + 1], self.ok[i, a], self.ok[i, a + 1]
            zm, okm = (z0 + z1) / 2, ok0 * ok1
            u0, um, u1 = ekf_model.stage_controls(
                self.u[i, a], self.u[i, a + 1], self.cfg.control_interpolation
            )
            k1 = slope(s, u0, z0, ok0)
            k2 = slope(s + dt / 2 * k1, um, zm, okm)
            k3 = slope(s + dt / 2 * k2, um, zm, okm)
            k4 = slope(s + dt * k3, u1, z1, ok1)
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.isfinite(s).all():
                raise RotorwindError(f"EKF diverged at t = {self.t[a]:.2f} s")
            self.G[i, n + 1] = s
            lin = np.concatenate([s[:9], s[12:]])
            if a + 1 in self.startup[i]:
                gain = self.startup[i][a + 1]
                refreshes.append((n + 1, gain))
            elif a + 1 == self.ends[i] or (
                a + 1 > self.ends[i]
                and np.max(np.abs(lin - gain.lin) / self.scales) > self.cfg.refresh_threshold
            ):
                warm = gain.P_inf if gain.fixed else gain.P
                gain = self._exact_gain(s, self.u[i, a + 1], warm)
                refreshes.append((n + 1, gain))
        return refreshes

    def run(self):
        """(wind, pvar, innov, refreshes, info), as `KalmanBucyFilter._sequential`."""
        super().run()
        info = self.info(gain_newton_steps=self.newton_steps, riccati_solves=self.riccati_solves)
        return self.wind, self.pvar, self.innov, self.refreshes, info
