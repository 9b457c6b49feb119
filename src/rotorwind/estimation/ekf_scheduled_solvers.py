"""The scheduled EKF's solvers: `_ScheduledSequential` (the reference, sample by sample) and
`_ScheduledRelaxation` (Newton waveform relaxation on a sliding window), with the gains looked
up in the `GainTable` at every node; `_Run` holds what both share."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from ..errors import RotorwindError
from .base import Batch
from .ekf_gain_table import GainTable, schedule_variables
from .ekf_kernel import solve_window
from .ekf_model import stage_controls
from .ekf_sequential import _initial_state
from .relaxation import WindowRelaxation

if TYPE_CHECKING:  # the filter owns its solver; only the annotation refers back
    from .ekf_scheduled import ScheduledKalmanFilter


class _Run:
    """What both solvers share: inputs, outputs, lookups at committed nodes, RK4 steps."""

    def __init__(self, flt: ScheduledKalmanFilter, table: GainTable, b: Batch, z, u):
        self.flt, self.cfg, self.table, self.dt, self.t = flt, flt.cfg, table, b.dt, b.t
        self.B, self.N = b.valid.shape
        self.wind = np.zeros((self.B, self.N, 3))
        self.pvar = np.zeros((self.B, self.N, 3))
        self.innov = np.zeros((self.B, self.N))
        self.lookups = np.zeros(self.B, dtype=int)
        self.clamped = np.zeros((self.B, 2), dtype=int)
        self.clamped_any = np.zeros(self.B, dtype=int)
        self.s0 = np.concatenate([_initial_state(b, z).numpy(), np.zeros((self.B, 3))], 1)

    def lookup(self, s):
        """K (..., 15, 12) at states s (..., 15) and the located cells (clamped)."""
        cells, outside = self.table.locate(*schedule_variables(s))
        return self.table.interpolate("K", cells), cells, outside

    def record(self, i, rows, nodes, z, ok):
        """Outputs at samples `rows` of flight i from committed nodes (n, 15); counts their
        lookups and applies the out-of-table policy."""
        cells, outside = self.table.locate(*schedule_variables(nodes))
        self.wind[i, rows] = nodes[:, 12:]
        self.pvar[i, rows] = self.table.interpolate("pww", cells)
        e = (z - nodes[:, :12]) * ok[:, None]
        self.innov[i, rows] = np.sqrt((e * e).sum(-1))
        self.lookups[i] += len(nodes)
        self.clamped[i] += outside.sum(1)
        self.clamped_any[i] += int(outside.any(0).sum())
        if self.flt.schedule.out_of_table == "error" and outside.any():
            k = int(np.argmax(outside.any(0)))
            V, h = schedule_variables(nodes[k])
            lo, hi = self.table.axes[0][[0, -1]], self.table.axes[1][[0, -1]]
            raise RotorwindError(
                f"scheduled EKF: the estimate left the gain table at t = "
                f"{self.t[rows][k]:.2f} s (flight {i}): airspeed {V:.2f} m/s in "
                f"[{lo[0]:g}, {lo[1]:g}], altitude {h:.1f} m in [{hi[0]:g}, {hi[1]:g}] "
                "(estimator.schedule.*_range; or out_of_table: clamp)"
            )

    def slope(self, s, K, un, zz, ok, call=None):
        """Eq. (35) at augmented states s (B', 15) with gains K (B', 15, 12): torch in and out."""
        f = (call or self.flt.model.rhs)(s[:, :12], un, s[:, 12:])
        corr = torch.einsum("bij,bj->bi", K, (zz - s[:, :12]) * ok[:, None])
        return torch.cat([f + corr[:, :12], corr[:, 12:] - self.flt.wind_decay * s[:, 12:]], 1)

    def rk4(self, s, K, un, un1, z0, z1, ok0, ok1, call=None):
        """One RK4 step of the filter from s (B', 15) over dt, K held; measurements linear in
        between (their mean at the midpoint), controls u_n, u_n+1 by
        `ekf_model.stage_controls`, as the refreshed filter."""
        dt = self.dt
        zm, okm = (z0 + z1) / 2, ok0 * ok1
        u0, um, u1 = stage_controls(un, un1, self.flt.cfg.control_interpolation)
        k1 = self.slope(s, K, u0, z0, ok0, call)
        k2 = self.slope(s + dt / 2 * k1, K, um, zm, okm, call)
        k3 = self.slope(s + dt / 2 * k2, K, um, zm, okm, call)
        k4 = self.slope(s + dt * k3, K, u1, z1, ok1, call)
        return s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


class _ScheduledSequential(_Run):
    """The reference: Eq. (35) sample by sample, one lookup per sample, batched over flights."""

    def __init__(self, flt, table, b, z, u):
        super().__init__(flt, table, b, z, u)
        self.z, self.u = z, u
        self.ok = b.valid.to(torch.float64)

    def run(self):
        s = self.s0.copy()
        zn, okn = self.z.numpy(), self.ok.numpy()
        for n in range(self.N):
            for i in range(self.B):
                self.record(i, [n], s[i : i + 1], zn[i, n : n + 1], okn[i, n : n + 1])
            if n == self.N - 1:
                break
            K, _, _ = self.lookup(s)
            st = self.rk4(
                torch.from_numpy(s),
                torch.from_numpy(K),
                self.u[:, n],
                self.u[:, n + 1],
                self.z[:, n],
                self.z[:, n + 1],
                self.ok[:, n],
                self.ok[:, n + 1],
            )
            s = st.numpy().copy()
            if not np.isfinite(s).all():
                raise RotorwindError(f"scheduled EKF diverged at t = {self.t[n]:.2f} s")

    def info(self):
        return {"solver": "sequential"}


class _ScheduledRelaxation(_Run, WindowRelaxation):
    """Newton waveform relaxation of the scheduled filter's RK4 recursion (sliding window).

    The window machinery is `relaxation.WindowRelaxation`'s; the gains are the table's at each
    step's start, and the iteration matrix one per flight and sweep (see `_linearise`)."""

    def __init__(self, flt, table, b, z, u):
        _Run.__init__(self, flt, table, b, z, u)
        WindowRelaxation.__init__(self, flt, b, z, u, self.s0)
        for i in range(self.B):
            self.record(i, [0], self.s0[i : i + 1], self.z[i, :1], self.ok[i, :1])

    def _linearise(self):
        """K of each step (the table's at its start node), and the plan (M, KC) (B, 15, 15):
        the recursion linearised about the stored points, with one iteration matrix per
        flight and sweep: A_a and K of the table at the window's front (the table's A
        instead of the Jacobian at the estimate, and K's slow variation, only cost sweeps)."""
        K, _, _ = self.lookup(self.G[:, :-1])  # (B, W, 15, 12): the gain of each step
        Kf, cells, _ = self.lookup(self.G[:, 0])
        KC = np.zeros((self.B, 15, 15))
        KC[..., :12] = Kf
        M = self.table.interpolate("Aa", cells) - KC
        return K, (M, KC)

    def _solve(self, plan, oks, rho):
        """The linearised recursion per flight, each with its one iteration matrix
        (`relaxation.affine_sweep`)."""
        M, KC = plan
        seg = np.broadcast_to(np.arange(self.B)[:, None], (self.B, self.W))
        return solve_window(M, KC, seg, oks, rho, self.dt)

    def _record(self, i, c, refreshes):
        """Outputs of window nodes 1..c of flight i (lookups counted, out-of-table policy)."""
        f0 = self.front[i]
        rows = np.arange(f0 + 1, f0 + c + 1)
        self.record(i, rows, self.G[i, 1 : c + 1], self.z[i, rows], self.ok[i, rows])

    def _steps(self, i, m, rhs):
        """m sequential RK4 steps of flight i from its front (where the sweeps stall)."""
        f0 = self.front[i]
        s = torch.from_numpy(self.G[i, :1].copy())
        for n in range(m):
            a = f0 + n
            K, _, _ = self.lookup(s.numpy())
            z0, z1 = (
                torch.from_numpy(self.z[i, a : a + 1]),
                torch.from_numpy(self.z[i, a + 1 : a + 2]),
            )
            ok0 = torch.from_numpy(self.ok[i, a : a + 1])
            ok1 = torch.from_numpy(self.ok[i, a + 1 : a + 2])
            un = torch.from_numpy(self.u[i, a : a + 1])
            un1 = torch.from_numpy(self.u[i, a + 1 : a + 2])
            s = self.rk4(s, torch.from_numpy(K), un, un1, z0, z1, ok0, ok1, rhs)
            if not bool(torch.isfinite(s).all()):
                raise RotorwindError(f"scheduled EKF diverged at t = {self.t[a]:.2f} s")
            self.G[i, n + 1] = s[0].numpy()
        # Unlike the refreshed filter's, these nodes count as never swept in sweeps_per_sample.
        self.age[i, 1 : m + 1] = 0
