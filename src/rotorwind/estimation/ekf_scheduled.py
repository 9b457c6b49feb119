"""Scheduled extended Kalman-Bucy filter: the gain tabulated a priori over airspeed and altitude.

The paper (discussion after Fig. 8): "If, in the KF method, H, F and K were a priori scheduled
with the slow state variables (airspeed and altitude), the procedure would be more efficient.
Nevertheless, ... the scheduled Kalman filter calculates velocities that do not always tend to
the real value of the wind velocity."  This is that variant, next to the refreshed filter of
`ekf.py` (which re-linearises at the current estimate whenever it drifts 5 %).

Table (before the flight).  At every node (V_i, h_j) of a grid of airspeed and altitude: the
level trim of the filter's own model f_NN in zero wind, heading north (`vehicle.trim`); A, H
there (`KalmanBucyFilter._jacobians`, autograd or centred differences as configured); K and P
from the very Riccati equation, Q_a and R of the refreshed filter (`KalmanBucyFilter.gain`:
V of Eq. (33) with F = H, the wind and state process noises, R = sigma^2 dt).  H and F enter
the filter only through K (the prediction keeps the nonlinear f_NN), so the table holds K, the
wind block of P (the reported wind variance) and A_a (only the parallel solver's iteration
matrix: it changes the sweep count, not the result).  The trims and Jacobians depend on the
model and the grid only and are kept per coefficient set; K is recomputed per sample time
(R depends on it) and per Q (the evaluation sets V of Eq. (33) per case).  Why f_NN and not the
analytic "truth" model: K must be the steady gain of the system the filter integrates; the
analytic model is what the simulator flies, which the onboard filter does not know.

In flight.  Eq. (35), x_e' = f_NN(x_e, u, w_e) + K_x (z - x_e), w_e' = K_w (z - x_e) (- w_e/T_w
for the Gauss-Markov wind), with K bilinear in (V, h) at the current estimate: V = |v_e -
R_bi w_e| the airspeed relative to the estimated wind, h = -z_e.  One table lookup per sample
(K held over the RK4 step, as the refreshed filter holds its gain between refreshes); no
Jacobian and no Riccati equation during the flight.  A lookup outside the table is clamped to
its edge, counted per flight and warned about once (`out_of_table: clamp`), or stops the
filter with the time and the offending value (`out_of_table: error`).

Two solvers, as for the refreshed filter (same EKFConfig keys): ``sequential`` (the reference,
sample by sample, four model calls each) and ``parallel`` (default): Newton waveform relaxation
on a sliding window.  A sweep evaluates f_NN at every RK4 stage point of the window in one call,
looks the gains up at every node, and solves the RK4 recursion linearised about the stored
points (A_a from the table, dK/dx neglected) as the affine chain d_n+1 = Phi_n d_n + c_n; the
leading samples that moved less than `tol` are committed.  Its fixed point is the sequential
RK4 recursion with the same lookups, so the two agree to `tol`; the approximations only set the
sweep count.  Where the sweeps stall it steps on sequentially.

Limits of the schedule (as the paper's): the trims are level, heading north, in zero wind; the
attitude, sideslip and rates of a real flight in wind are not schedule variables.  The model's
air density is constant (ISA at the reference altitude, conf/vehicle), so K does not depend on
h at all here: the altitude axis is kept because the paper schedules with it.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import asdict, dataclass

import numpy as np
import torch

from .. import config as C
from ..errors import ConfigError, RotorwindError, TrimError
from ..gcpause import without_gc
from ..vehicle.trim import trim_level
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .ekf import EKFConfig, KalmanBucyFilter, _initial_state
from .relaxation import WindowRelaxation, _chain, linear_rk4

OUT_OF_TABLE = ("clamp", "error")
SCHEDULE_KEYS = ("airspeed", "altitude")


@dataclass(frozen=True)
class ScheduleConfig:
    """Grid of the gain table and what to do outside it."""

    airspeed_nodes: tuple  # m/s, increasing
    altitude_nodes: tuple  # m, increasing
    out_of_table: str = "clamp"

    @classmethod
    def from_config(cls, cfg, prefix: str = "estimator.") -> ScheduleConfig:
        cfg = C.to_plain(cfg)
        sched = C.get(cfg, "schedule", prefix)
        p = prefix + "schedule."
        if not isinstance(sched, dict):
            raise ConfigError(prefix + "schedule", f"expected a mapping, got {sched!r}")
        policy = str(C.get(sched, "out_of_table", p))
        if policy not in OUT_OF_TABLE:
            raise ConfigError(p + "out_of_table", f"unknown {policy!r}; one of {OUT_OF_TABLE}")
        return cls(
            airspeed_nodes=_axis(sched, "airspeed_range_mps", "airspeed_nodes", p),
            altitude_nodes=_axis(sched, "altitude_range_m", "altitude_nodes", p),
            out_of_table=policy,
        )


def _axis(cfg, range_key, nodes_key, prefix):
    lo, hi = C.vector(cfg, range_key, 2, prefix, lo=0.0)
    if not hi > lo:
        raise ConfigError(prefix + range_key, f"need [low, high] with high > low, got {[lo, hi]}")
    n = C.get(cfg, nodes_key, prefix)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError(prefix + nodes_key, f"expected an integer >= 2, got {n!r}")
    return tuple(float(v) for v in np.linspace(lo, hi, n))


class GainTable:
    """Arrays tabulated on a (V, h) grid, bilinear in between.

    values: name -> (nV, nh, ...) arrays.  `locate` finds the cell and the weights of points
    (clamped into the grid, with masks of the points that were outside); `interpolate` blends
    the four corners.  Exact at the nodes and for tables linear in (V, h) (to round-off).
    """

    def __init__(self, airspeed, altitude, values: dict):
        self.axes = (np.asarray(airspeed, dtype=float), np.asarray(altitude, dtype=float))
        for name, ax in zip(SCHEDULE_KEYS, self.axes, strict=True):
            if ax.ndim != 1 or ax.size < 2 or not (np.diff(ax) > 0).all():
                raise RotorwindError(f"gain table: {name} nodes must be >= 2 and increasing")
        shape = tuple(ax.size for ax in self.axes)
        for name, v in values.items():
            if v.shape[:2] != shape:
                raise RotorwindError(f"gain table: '{name}' is {v.shape[:2]}, grid {shape}")
        self.values = values

    def locate(self, V, h):
        """Corners and weights of points V, h (...,): (corners (..., 4) flat node indices,
        weights (..., 4), outside (2, ...) masks of the points beyond each axis' range, which
        get the edge value)."""
        cells, outside = [], []
        for ax, s in zip(self.axes, (V, h), strict=True):
            s = np.asarray(s, dtype=float)
            out = (s < ax[0]) | (s > ax[-1]) | ~np.isfinite(s)
            s = np.clip(np.nan_to_num(s, nan=ax[0]), ax[0], ax[-1])
            i = np.clip(np.searchsorted(ax, s, side="right") - 1, 0, ax.size - 2)
            cells.append((i, (s - ax[i]) / (ax[i + 1] - ax[i])))
            outside.append(out)
        (i, a), (j, b) = cells
        nh = self.axes[1].size
        corners = np.stack([i * nh + j, (i + 1) * nh + j, i * nh + j + 1, (i + 1) * nh + j + 1], -1)
        weights = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], -1)
        return (corners, weights), np.stack(outside)

    def interpolate(self, name: str, cells):
        """values[name] at the located points: (..., *entry shape).  At a node the weights
        are (1, 0, 0, 0) (or a permutation), so the node's entry comes back exactly."""
        corners, weights = cells
        v = self.values[name]
        flat = v.reshape(v.shape[0] * v.shape[1], -1)
        out = np.einsum("...k,...kf->...f", weights, flat[corners])
        return out.reshape(*weights.shape[:-1], *v.shape[2:])


def schedule_variables(s: np.ndarray):
    """(V, h) of augmented states s (..., 15): airspeed |v - R_bi w| [m/s] relative to the
    estimated wind s[12:15] (NED), altitude -z [m]."""
    phi, th, psi = s[..., 3], s[..., 4], s[..., 5]
    cf, sf, ct, st, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(th),
        np.sin(th),
        np.cos(psi),
        np.sin(psi),
    )
    ug, vg, wg = s[..., 12], s[..., 13], s[..., 14]
    # R_ib^T w, R_ib body -> NED (3-2-1), as vehicle.dynamics.wind_in_body
    wb = (
        ct * cp * ug + ct * sp * vg - st * wg,
        (sf * st * cp - cf * sp) * ug + (sf * st * sp + cf * cp) * vg + sf * ct * wg,
        (cf * st * cp + sf * sp) * ug + (cf * st * sp - sf * cp) * vg + cf * ct * wg,
    )
    V = np.sqrt(sum((s[..., k] - wb[k]) ** 2 for k in range(3)))
    return V, -s[..., 11]


class _FloatModel:
    """The torch-only network model behind the float interface `trim_level` calls."""

    def __init__(self, model):
        self.model = model

    def evaluate(self, x, u, w):
        with torch.no_grad():
            xd, g, aux = self.model.evaluate(
                torch.tensor(x, dtype=torch.float64),
                torch.tensor(u, dtype=torch.float64),
                torch.tensor(w, dtype=torch.float64),
            )
        return tuple(xd.tolist()), tuple(g.tolist()), {k: float(v) for k, v in aux.items()}

    def rhs(self, x, u, w):
        return self.evaluate(x, u, w)[0]


# Trims and Jacobians per (coefficient set, vehicle, grid, Jacobian kind): the a-priori part.
# The coefficient set is held with its entry, so its id cannot be reused while cached.
_LINEARISATIONS: dict = {}


class ScheduledKalmanFilter(KalmanBucyFilter):
    """Kalman-Bucy filter with K from a gain table scheduled with airspeed and altitude."""

    name = "ekf_scheduled"

    def __init__(self, model, cfg: EKFConfig, schedule: ScheduleConfig):
        super().__init__(model, cfg)
        self.schedule = schedule
        self._tables = {}

    # -- the table -------------------------------------------------------------------------
    def _cache_key(self):
        coefs = getattr(self.model.loads, "coefs", self.model.loads)
        s = self.schedule
        key = (
            id(coefs),
            self.model.params.digest(),
            s.airspeed_nodes,
            s.altitude_nodes,
            self.cfg.jacobian,
        )
        return key, coefs

    def linearisations(self) -> dict:
        """Trim state (nV, nh, 12), controls (.., 4), A (.., 12, 12), H (.., 12, 3) at every
        node; built once per model and grid (`built_s`: the time it took)."""
        key, coefs = self._cache_key()
        hit = _LINEARISATIONS.get(key)
        if hit is not None and hit[0] is coefs:
            return hit[1]
        start = time.perf_counter()
        s = self.schedule
        nV, nh = len(s.airspeed_nodes), len(s.altitude_nodes)
        out = {
            "state": np.zeros((nV, nh, 12)),
            "controls": np.zeros((nV, nh, 4)),
            "A": np.zeros((nV, nh, 12, 12)),
            "H": np.zeros((nV, nh, 12, 3)),
        }
        loads = self.model.loads
        counter = getattr(loads, "envelope", None)
        if counter is not None:
            loads.envelope = None  # the table's evaluations are not the flight's
        try:
            fm = _FloatModel(self.model)
            for i, V in enumerate(s.airspeed_nodes):
                for j, h in enumerate(s.altitude_nodes):
                    try:
                        tr = trim_level(fm, V, h)
                    except TrimError as exc:
                        raise RotorwindError(
                            f"scheduled EKF: no level trim of the filter's model at the table "
                            f"node V = {V:g} m/s, h = {h:g} m ({exc}); narrow "
                            "estimator.schedule.airspeed_range_mps / altitude_range_m"
                        ) from exc
                    x = torch.tensor(tr.state, dtype=torch.float64)
                    u = torch.tensor(tr.controls, dtype=torch.float64)
                    A, H = self._jacobians(x, u, torch.zeros(3, dtype=torch.float64))
                    out["state"][i, j], out["controls"][i, j] = tr.state, tr.controls
                    out["A"][i, j], out["H"][i, j] = A, H
        finally:
            if counter is not None:
                loads.envelope = counter
        out["built_s"] = time.perf_counter() - start
        _LINEARISATIONS[key] = (coefs, out)
        return out

    def table(self, dt: float) -> GainTable:
        """The gain table for samples every dt (R = sigma^2 dt), from the cached trims."""
        if dt in self._tables:
            return self._tables[dt]
        self.set_sample_time(dt)
        lin = self.linearisations()
        A, H = lin["A"], lin["H"]
        nV, nh = A.shape[:2]
        K, pww = np.zeros((nV, nh, 15, 12)), np.zeros((nV, nh, 3))
        for i in range(nV):
            for j in range(nh):
                try:
                    K[i, j], P = self.gain(A[i, j], H[i, j])
                except RotorwindError as exc:
                    V, h = self.schedule.airspeed_nodes[i], self.schedule.altitude_nodes[j]
                    raise RotorwindError(
                        f"scheduled EKF: table node V = {V:g} m/s, h = {h:g} m: {exc}"
                    ) from exc
                pww[i, j] = np.diagonal(P[12:, 12:])
        s = self.schedule
        table = GainTable(
            s.airspeed_nodes,
            s.altitude_nodes,
            {"K": K, "Aa": self.augmented(A, H), "pww": pww},
        )
        self._tables[dt] = table
        return table

    # -- filter --------------------------------------------------------------------------------
    @without_gc
    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        t_table = time.perf_counter()
        cached = dt_cached = b.dt in self._tables
        if not cached:
            cached = self._cache_key()[0] in _LINEARISATIONS
        table = self.table(b.dt)
        table_s = time.perf_counter() - t_table
        start = time.perf_counter()
        env = envelope_counter(self.model)
        self.set_sample_time(b.dt)
        z = hold_last(b.meas, b.valid)
        u = hold_last(b.controls, b.valid)
        with torch.no_grad():
            if self.cfg.solver == "parallel":
                run = _ScheduledRelaxation(self, table, b, z, u)
            else:
                run = _ScheduledSequential(self, table, b, z, u)
            run.run()
        B = len(run.wind)
        n_out = run.clamped.sum(0)
        if n_out.any():
            warnings.warn(
                f"scheduled EKF: {int(run.clamped_any.sum())} of {int(run.lookups.sum())} "
                f"gain-table lookups outside the table (airspeed {int(n_out[0])}, altitude "
                f"{int(n_out[1])}), clamped to its edge",
                RuntimeWarning,
                stacklevel=2,
            )
        per = [
            {
                "refreshes": 0,
                "table_lookups": int(run.lookups[i]),
                "table_clamped": int(run.clamped_any[i]),
                "table_clamped_airspeed": int(run.clamped[i, 0]),
                "table_clamped_altitude": int(run.clamped[i, 1]),
                "innovation_rms": float(np.sqrt(np.mean(run.innov[i] ** 2))),
            }
            for i in range(B)
        ]
        lin = self.linearisations()
        info = {
            **run.info(),
            "riccati_solves": 0,
            "table_nodes": [len(self.schedule.airspeed_nodes), len(self.schedule.altitude_nodes)],
            "table_time_s": table_s,
            "table_cached": bool(dt_cached),
            "trims_cached": bool(cached),
            "table_trim_build_s": float(lin["built_s"]),
        }
        config = {**asdict(self.cfg), "schedule": asdict(self.schedule)}
        return finish(
            self.name,
            b,
            run.wind,
            time.perf_counter() - start,
            env,
            config,
            per,
            info,
            [{"wind_var": run.pvar[i]} for i in range(B)],
        )


def _affine_rk4(d, M, KC, gap, dt, rho=None):
    """One RK4 step of the error system e' = (M + gap_k KC) e for W rows at once.

    d (W, 15) start deviations; M = A_a - K C and KC (15, 15); gap (W, 4): 1 at stages without
    innovation (dropouts), or None; rho (W, 4, 15): residuals added to stages 2-4 and to the
    end (None: zero).  Returns the stages (W, 4, 15) and the end (W, 15): `ekf._rk4_error_step`
    with one matrix for the whole window, so each product is one (W, 15) x (15, 15) GEMM."""
    Mt, KCt = M.T, KC.T

    def slope(k, v):
        out = v @ Mt
        return out if gap is None else out + gap[:, k, None] * (v @ KCt)

    rows = None if rho is None else [rho[:, k] for k in range(4)]
    return linear_rk4(d, slope, rows, dt, 1)


def _transitions(M, KC, oks, dt):
    """Phi (W, 15, 15) of each step for the window's innovation masks oks (W, 4): one RK4
    transition per dropout pattern (ok at the step's start, at its end), gathered per step."""
    ok0, ok1 = oks[:, 0].astype(int), oks[:, 3].astype(int)
    code = 2 * ok0 + ok1
    Phi = np.empty((4, 15, 15))
    for pat in np.unique(code):
        p0, p1 = pat // 2, pat % 2
        okp = np.array([p0, p0 * p1, p0 * p1, p1], dtype=float)
        gap = None if okp.all() else np.broadcast_to(1.0 - okp, (15, 4))
        _, end = _affine_rk4(np.eye(15), M, KC, gap, dt)
        Phi[pat] = end.T  # row r of the result is Phi applied to e_r
    return Phi[code]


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

    def rk4(self, s, K, un, z0, z1, ok0, ok1, call=None):
        """One RK4 step of the filter from s (B', 15) over dt, K held; measurements linear in
        between (their mean at the midpoint), controls held, as the refreshed filter."""
        dt = self.dt
        zm, okm = (z0 + z1) / 2, ok0 * ok1
        k1 = self.slope(s, K, un, z0, ok0, call)
        k2 = self.slope(s + dt / 2 * k1, K, un, zm, okm, call)
        k3 = self.slope(s + dt / 2 * k2, K, un, zm, okm, call)
        k4 = self.slope(s + dt * k3, K, un, z1, ok1, call)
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
        """The affine chain per flight, each with its one iteration matrix."""
        B, W, dt = self.B, self.W, self.dt
        M, KC = plan
        d = np.zeros((B, W + 1, 15))
        dst = np.zeros((B, W, 4, 15))
        for i in range(B):
            gap = None if oks[i].all() else 1.0 - oks[i]
            _, c = _affine_rk4(np.zeros((W, 15)), M[i], KC[i], gap, dt, rho[i])
            Phi = _transitions(M[i], KC[i], oks[i], dt)
            d[i] = _chain(Phi[None], c[None])[0]
            dst[i], _ = _affine_rk4(d[i, :-1], M[i], KC[i], gap, dt, rho[i])
        return d, dst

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
            s = self.rk4(s, torch.from_numpy(K), un, z0, z1, ok0, ok1, rhs)
            if not bool(torch.isfinite(s).all()):
                raise RotorwindError(f"scheduled EKF diverged at t = {self.t[a]:.2f} s")
            self.G[i, n + 1] = s[0].numpy()
        # Unlike the refreshed filter's, these nodes count as never swept in sweeps_per_sample.
        self.age[i, 1 : m + 1] = 0
