"""Closed-loop simulation of B flights at once (ensembles, Monte Carlo; issue 14).

The same closed loop as `flight.simulate.simulate`: x' = f(x, u_ref - Gamma dx, w), the law
evaluated at every RK4 stage, the same wind arrays (half-step samples and left limits).  Where
the single flight's compiled loop flies every flight of the batch (`engine="auto"`: numba, the
analytic vehicle, `StabilityAugmentation`s; `flight/sim_loop.py`), the flights are flown one
after another through it: each is then its single flight bit for bit, ~4 us a flight-step.
Otherwise (`engine="arrays"`, or no numba, or another load model) the
analytic vehicle runs through its flattened kernel (`vehicle.kernel.AnalyticRHS`) on float64
numpy arrays of one chunk of flights, state as (12, B) (a component is a contiguous (B,) row,
so every kernel op is one ufunc over the chunk); another load model goes through
`VehicleModel.evaluate` on (B, 12) tensors.  Each flight keeps its own
`StabilityAugmentation`: the refresh rule runs per flight at step starts on that flight's state
(the same decision as the single-flight loop, with scipy's design), and the gains of all
flights are stacked for the stages.  A plan's moving reference is taken from each
controller's `set_time`.  Altitude shear is not supported here (refused).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import ConfigError, EnvelopeError
from ..gcpause import without_gc
from ..vehicle.dynamics import AnalyticLoads, VehicleModel
from ..vehicle.kernel import AUX_NAMES, AnalyticRHS
from .lqr import N_REG
from .simulate import SimConfig, SimResult, _compiled, _compiles

ENGINES = ("auto", "arrays")

AUX = AUX_NAMES
# flights per chunk: amortises the per-op overhead of the ~250 ufuncs of a stage (measured on the
# loaded 2-core machine, docs/profile.md: chunks of 512 -> 17k, 2048 to 8192 -> 30-46k steps/s)
CHUNK = 4096


@dataclass
class BatchSimResult:
    """Logged arrays of B flights (N samples at the log rate)."""

    t: np.ndarray  # (N,)
    state: np.ndarray  # (B, N, 12)
    state_dot: np.ndarray  # (B, N, 12)
    controls: np.ndarray  # (B, N, 4)
    wind: np.ndarray  # (B, N, 3) NED
    accel: np.ndarray  # (B, N, 3)
    aux: dict  # name -> (B, N)
    wall_time: float  # s
    refreshes: list  # per flight

    def flight(self, b: int) -> SimResult:
        """Flight b as the single simulator's result (wall_time: the batch's share)."""
        return SimResult(
            t=self.t,
            state=self.state[b],
            state_dot=self.state_dot[b],
            controls=self.controls[b],
            wind=self.wind[b],
            accel=self.accel[b],
            aux={a: v[b] for a, v in self.aux.items()},
            wall_time=self.wall_time / len(self.refreshes),
            refreshes=self.refreshes[b],
        )


class _Controllers:
    """B controllers' references and gains as stacked (.., B) arrays, updated where they
    change."""

    def __init__(self, sases):
        self.sases = list(sases)
        self.scale = np.stack([s.scale for s in self.sases], -1)  # (9, B)
        self.threshold = np.array([s.cfg.threshold for s in self.sases])  # (B,)
        self.moving = any(getattr(s, "reference", None) is not None for s in self.sases)
        self._stack()

    def _stack(self):
        self.gain = np.stack([s.gain for s in self.sases], -1)  # (4, 9, B)
        self.x_lin = np.stack([s.x_lin for s in self.sases], -1)  # (9, B)
        # one Gamma for every flight (copies of one design, before any refresh): a (4, 9)
        # matrix product, ~5x cheaper than the per-flight einsum
        same = bool((self.gain == self.gain[..., :1]).all())
        self.shared = np.ascontiguousarray(self.gain[..., 0]) if same else None
        self._refs()

    def _refs(self):
        self.x_ref = np.stack([np.asarray(s.x_ref, float) for s in self.sases], -1)  # (9, B)
        self.u_ref = np.stack([np.asarray(s.u_ref, float) for s in self.sases], -1)  # (4, B)

    def set_time(self, t: float):
        if self.moving:
            for s in self.sases:
                s.set_time(t)
            self._refs()

    def law(self, x: np.ndarray) -> np.ndarray:
        """u = u_ref - Gamma (x - x_ref) per flight, (4, B)."""
        if self.shared is not None:
            return self.u_ref - self.shared @ (x[:N_REG] - self.x_ref)
        return self.u_ref - np.einsum("kib,ib->kb", self.gain, x[:N_REG] - self.x_ref)

    def step_start(self, x: np.ndarray) -> np.ndarray:
        """Each controller's refresh rule at its own state, then the law (as `sas(x)`): the
        drift test for all flights at once; only a flight past it goes through its own
        controller (which repeats the test and redesigns Gamma with scipy)."""
        drift = (np.abs(x[:N_REG] - self.x_lin) / self.scale).max(0)
        changed = False
        for i in np.flatnonzero(drift > self.threshold * (1 - 1e-9)).tolist():
            before = self.sases[i].refreshes  # the 1e-9 margin: the controller's own test decides
            self.sases[i](x[:, i].tolist())
            changed |= self.sases[i].refreshes != before
        if changed:
            self._stack()
        return self.law(x)


def _check(t: float, x: np.ndarray, V, cfg: SimConfig, first: int):
    """The single simulator's envelope checks, per flight (first: the chunk's first flight):
    the state before the controllers see it (V None), then the airspeed V (B,) of that state."""
    lo, hi = cfg.airspeed_range
    with np.errstate(invalid="ignore"):  # a NaN fails every comparison: the per-flight search
        if V is None:
            if np.isfinite(x).all() and np.abs(x[3:5]).max() <= cfg.max_attitude:
                return
        elif V.min() >= lo and V.max() <= hi:
            return
        bad = ~np.isfinite(x).all(0)
        bad |= (np.abs(x[3]) > cfg.max_attitude) | (np.abs(x[4]) > cfg.max_attitude)
        if V is not None:
            bad |= (V < cfg.airspeed_range[0]) | (V > cfg.airspeed_range[1])
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise EnvelopeError(
            f"flight {first + i} of the batch left the envelope at t = {t:.3f} s "
            f"(non-finite state, attitude beyond +-{math.degrees(cfg.max_attitude):.0f} deg or "
            f"airspeed outside {list(cfg.airspeed_range)} m/s): state {x[:, i].tolist()}"
        )


def _rhs(model: VehicleModel):
    """f(x (12, B), u (4, B), w (3, B)) -> (x_dot (12, B), accel (3, B), aux (6, B)); with
    full=False x_dot alone."""
    if type(model) is VehicleModel and type(model.loads) is AnalyticLoads:
        # one kernel per chunk: its inflow solve starts from the chunk's last roots
        kernel = AnalyticRHS(model.params, arrays=True, warm_start=True).evaluate

        def analytic(x, u, w, full=True):
            if not full:  # an RK4 stage needs x_dot only (np.array: 3x cheaper than np.stack)
                return np.array(kernel(x, u, w, False))
            xdot, acc, aux = kernel(x, u, w)
            return np.array(xdot), np.array(acc), np.array(aux)

        return analytic

    def generic(x, u, w, full=True):
        xdot, acc, aux = model.evaluate(
            *(torch.as_tensor(np.ascontiguousarray(a.T)) for a in (x, u, w))
        )
        if not full:
            return xdot.numpy().T
        return xdot.numpy().T, acc.numpy().T, torch.stack([aux[a] for a in AUX]).numpy()

    return generic


def _axpy(x, h, k, out):
    """x + h k into out, in place: (12, B) temporaries cost more in allocation than in
    arithmetic (same values as x + h * k)."""
    np.multiply(k, h, out=out)
    out += x
    return out


def _rk4_rest(f, ctl, t, x, k1, wm, we, dt, stage):
    """The RK4 step from its first stage k1: x + dt/6 (k1 + 2 k2 + 2 k3 + k4) with the same
    operations in the same order, accumulated in place so that fewer (12, B) arrays are live
    (a fresh array: the logged rows keep the step's state); wm, we: the stages' winds."""
    h2 = dt / 2
    ctl.set_time(t + h2)
    xs = _axpy(x, h2, k1, stage)
    k = f(xs, ctl.law(xs), wm, False)  # k2
    acc = k * 2.0
    acc += k1
    xs = _axpy(x, h2, k, stage)
    k = f(xs, ctl.law(xs), wm, False)  # k3
    xs = _axpy(x, dt, k, stage)
    k *= 2.0
    acc += k
    ctl.set_time(t + dt)
    acc += f(xs, ctl.law(xs), we, False)  # k4
    acc *= dt / 6
    acc += x
    return acc


def _chunk(f, sases, wh, ends, x, n_steps, cfg, first):
    """One chunk's RK4 loop; wh (2 n_steps + 1, 3, B), ends (n_steps, 3, B), x (12, B)."""
    dt, every = cfg.dt, cfg.log_every
    ctl = _Controllers(sases)
    stage = np.empty_like(x)  # the stage states' buffer (each is used before the next is made)
    rows = []
    for n in range(n_steps + 1):
        t = n * dt
        _check(t, x, None, cfg, first)  # before the controllers see it, as the single loop does
        ctl.set_time(t)
        u = ctl.step_start(x)
        w1 = wh[2 * n]
        k1, acc, aux = f(x, u, w1)
        _check(t, x, aux[4], cfg, first)
        if n % every == 0:
            rows.append((x, k1, u, w1, acc, aux))
        if n == n_steps:
            break
        x = _rk4_rest(f, ctl, t, x, k1, wh[2 * n + 1], ends[n], dt, stage)
    # (N, C, B) -> (B, N, C) per logged quantity
    return [np.stack(c).transpose(2, 0, 1) for c in zip(*rows, strict=True)], ctl


@without_gc
def batch_simulate(
    model: VehicleModel,
    sases,
    wind_half: np.ndarray,
    x0: np.ndarray,
    n_steps: int,
    cfg: SimConfig,
    wind_left: np.ndarray | None = None,
    shear=None,
    chunk: int = CHUNK,
    engine: str = "auto",
) -> BatchSimResult:
    """RK4 of B closed loops at once; wind_half (B, 2 n_steps + 1, 3), x0 (B, 12), wind_left
    (B, n_steps, 3) or None (then wind_half[:, 2::2]); one controller per flight in `sases`;
    engine "auto": the compiled single-flight loop per flight where it applies, else (and
    with "arrays") numpy arrays of `chunk` flights at a time."""
    if shear is not None:
        raise ConfigError("case.wind.shear", "the batched simulator has no altitude shear")
    if engine not in ENGINES:
        raise ConfigError("engine", f"unknown {engine!r}; one of {ENGINES}")
    start = time.perf_counter()
    wh = np.asarray(wind_half, dtype=float)
    ends = wh[:, 2::2] if wind_left is None else np.asarray(wind_left, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    if wh.shape[0] != x0.shape[0] or len(sases) != x0.shape[0]:
        raise ConfigError("batch", "wind, initial states and controllers must have B rows each")
    if engine == "auto" and all(_compiles(model, s, None) for s in sases):
        return _one_by_one(model, sases, wh, ends, x0, n_steps, cfg, start)
    parts, refreshes = [], []
    for lo in range(0, x0.shape[0], max(1, int(chunk))):
        sl = slice(lo, lo + max(1, int(chunk)))
        cols, ctl = _chunk(
            _rhs(model),
            sases[sl],
            np.ascontiguousarray(wh[sl].transpose(1, 2, 0)),
            np.ascontiguousarray(ends[sl].transpose(1, 2, 0)),
            np.ascontiguousarray(x0[sl].T),
            n_steps,
            cfg,
            lo,
        )
        parts.append(cols)
        refreshes += [s.refreshes for s in ctl.sases]
    logs = [np.concatenate(c, 0) for c in zip(*parts, strict=True)]
    return _batch_result(logs, cfg, start, refreshes)


def _batch_result(logs, cfg: SimConfig, start: float, refreshes: list) -> BatchSimResult:
    """The result of logs (state, state_dot, controls, wind, accel, aux), each (B, N, ...)."""
    state, state_dot, controls, wind, accel, aux = logs
    return BatchSimResult(
        t=np.arange(state.shape[1]) * cfg.dt * cfg.log_every,
        state=state,
        state_dot=state_dot,
        controls=controls,
        wind=wind,
        accel=accel,
        aux={a: aux[..., i] for i, a in enumerate(AUX)},
        wall_time=time.perf_counter() - start,
        refreshes=refreshes,
    )


def _one_by_one(model, sases, wh, ends, x0, n_steps, cfg, start) -> BatchSimResult:
    """The flights one after another through the compiled loop (`simulate._compiled`)."""
    B, rows = len(sases), n_steps // cfg.log_every + 1
    out = [np.empty((B, rows, m)) for m in (12, 12, 4, 3, 3, len(AUX))]
    c = AnalyticRHS(model.params).c
    for b in range(B):
        try:
            logs = _compiled(model, sases[b], wh[b], ends[b], x0[b], n_steps, cfg, None, None, c)
        except EnvelopeError as err:
            raise EnvelopeError(f"flight {b} of the batch: {err}") from None
        for arr, log in zip(out, logs[1:], strict=True):
            arr[b] = log
    return _batch_result(out, cfg, start, [s.refreshes for s in sases])


def level_ensemble(setup, n_flights: int, duration: float | None = None):
    """Inputs of `batch_simulate` for n_flights of the setup's level case (as `run.fly` builds
    them), flight i with the wind seed case.seed + i (flight 0 is fly(setup)'s); duration [s]
    shortens the flights.  Returns (model, sases, wind_half, x0, n_steps, sim, wind_left)."""
    import copy

    from ..vehicle.dynamics import AnalyticLoads
    from ..vehicle.trim import trim_level
    from .lqr import StabilityAugmentation
    from .run import initial_wind, left_limit_correction
    from .wind import build_wind

    case, sim = setup.case, setup.sim
    if setup.plan is not None:
        raise ConfigError("case.plan", "level_ensemble builds level flights only")
    model = VehicleModel(setup.params, AnalyticLoads(setup.params))
    trim = trim_level(model, case.speed, case.altitude, wind=initial_wind(case))
    sas = StabilityAugmentation(model, trim, setup.lqr)
    n_steps = round((case.duration if duration is None else duration) / sim.dt)
    times, stride = sim.wind_times(n_steps)  # as run.prepare: the record's grid, then the stages
    wind = build_wind(case.wind, case.speed, case.altitude)
    if wind.shear is not None:
        raise ConfigError("case.wind.shear", "the batched simulator has no altitude shear")
    halves, lefts = [], []
    for i in range(n_flights):
        rng = np.random.default_rng(np.random.SeedSequence(case.seed + i).spawn(2)[0])
        halves.append(wind.sample(times, rng)[::stride])
        lefts.append(halves[-1][2::2] + left_limit_correction(wind, n_steps, sim.dt))
    sases = [copy.deepcopy(sas) for _ in range(n_flights)]
    x0 = np.tile(np.asarray(trim.state, dtype=float), (n_flights, 1))
    return model, sases, np.stack(halves), x0, n_steps, sim, np.stack(lefts)


def fly_batch(setups, chunk: int = CHUNK, engine: str = "auto") -> list:
    """`run.fly` of each setup, the closed loops flown together by `batch_simulate`: the same
    trims, controllers, wind and sensor-noise draws as fly(setup), flight by flight (e.g. one
    case's Monte-Carlo seeds).  The setups must share vehicle, simulator config and duration,
    and be level flights without altitude shear (ConfigError otherwise)."""
    from .run import finish, prepare

    setups = list(setups)
    if not setups:
        return []
    first = setups[0]
    for s in setups:
        if s.plan is not None:
            raise ConfigError("case.plan", "the batched simulator flies level cases only")
        if s.params != first.params or s.sim != first.sim or s.case.duration != first.case.duration:
            raise ConfigError(
                "batch", "flights of one batch need the same vehicle, sim config and duration"
            )
    inputs = [prepare(s) for s in setups]
    if any(i.shear is not None for i in inputs):
        raise ConfigError("case.wind.shear", "the batched simulator has no altitude shear")
    res = batch_simulate(
        inputs[0].model,
        [i.sas for i in inputs],
        np.stack([i.wind_half for i in inputs]),
        np.stack([np.asarray(i.trim.state, dtype=float) for i in inputs]),
        inputs[0].n_steps,
        first.sim,
        wind_left=np.stack([i.wind_left for i in inputs]),
        chunk=chunk,
        engine=engine,
    )
    return [
        finish(s, i, res.flight(b)) for b, (s, i) in enumerate(zip(setups, inputs, strict=True))
    ]
