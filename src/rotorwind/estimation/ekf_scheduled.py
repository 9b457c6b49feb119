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
from dataclasses import asdict

import numpy as np
import torch

from ..errors import RotorwindError, TrimError
from ..gcpause import without_gc
from ..vehicle.trim import trim_level
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .ekf import EKFConfig, KalmanBucyFilter
from .ekf_gain_table import (
    OUT_OF_TABLE,
    SCHEDULE_KEYS,
    GainTable,
    ScheduleConfig,
    schedule_variables,
)
from .ekf_scheduled_solvers import _ScheduledRelaxation, _ScheduledSequential

__all__ = [
    "OUT_OF_TABLE",
    "SCHEDULE_KEYS",
    "GainTable",
    "ScheduleConfig",
    "ScheduledKalmanFilter",
    "schedule_variables",
]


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
        speed = self.design_speed(lin["state"], np.zeros((nV, nh, 3)))  # the trims' (zero wind)
        K, pww = np.zeros((nV, nh, 15, 12)), np.zeros((nV, nh, 3))
        for i in range(nV):
            for j in range(nh):
                try:
                    K[i, j], P = self.gain(A[i, j], H[i, j], speed[i, j])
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
        """Wind estimates [m/s, NED] of a batch of flights with the gain looked up in the (V, h)
        table, one WindEstimate per flight."""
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
