"""Closed-loop simulation: vehicle (analytic loads) + LQR + wind, fixed-step RK4, logged flight.

The loop runs on Python floats: per step the arithmetic is tiny and a torch op would cost more
in call overhead than the whole step does in floats (see ARCHITECTURE.md, Speed).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from .. import config
from ..constants import DEG
from ..errors import ConfigError, EnvelopeError
from ..gcpause import without_gc
from ..jit import numba
from ..vehicle.dynamics import STATE_NAMES, AnalyticLoads, VehicleModel
from ..vehicle.kernel import AUX_NAMES, AnalyticRHS
from . import sim_loop
from .lqr import StabilityAugmentation
from .wind import ShearWind


@dataclass(frozen=True)
class SimConfig:
    dt: float  # s, RK4 step
    log_every: int  # internal steps per logged sample
    max_attitude: float  # rad
    airspeed_range: tuple[float, float]  # m/s
    wind_sample: float | None = None  # s, grid of the wind record; None: dt / 2

    @classmethod
    def from_config(cls, cfg, prefix: str = "sim.") -> SimConfig:
        cfg = config.to_plain(cfg)
        dt = config.number(cfg, "dt_s", prefix, lo=0.0, hi=0.02, strict_lo=True)
        rate = config.positive(cfg, "log_rate_hz", prefix)
        every = round(1.0 / (rate * dt))
        if every < 1 or abs(every * dt * rate - 1.0) > 1e-9:
            raise ConfigError(
                prefix + "log_rate_hz",
                f"1/(rate*dt) must be a whole number >= 1, got rate {rate} Hz with dt {dt} s",
            )
        lo, hi = config.vector(cfg, "airspeed_range_mps", 2, prefix, lo=0.0)
        grid = cfg.get("wind_sample_s")
        if grid is not None:
            grid = config.number(cfg, "wind_sample_s", prefix, lo=0.0, strict_lo=True)
            ratio = dt / 2 / grid
            if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:
                raise ConfigError(
                    prefix + "wind_sample_s",
                    f"dt/2 must be a whole multiple of it, got dt {dt} s and {grid} s "
                    "(or set it to null: the wind is then sampled at dt/2)",
                )
        return cls(
            dt,
            every,
            config.number(cfg, "max_attitude_deg", prefix, lo=0.0, hi=90.0) * DEG,
            (lo, hi),
            grid,
        )

    def wind_times(self, n_steps: int) -> tuple[np.ndarray, int]:
        """(times [s] of the wind record, stride): record[::stride] is the wind at the RK4
        stages' half steps (2 n_steps + 1 of them).  The record's grid is wind_sample, not
        dt / 2, so a turbulence draw does not depend on dt: flights at two steps see the same
        wind where their stages coincide."""
        grid = self.dt / 2 if self.wind_sample is None else self.wind_sample
        stride = round(self.dt / 2 / grid)
        return np.arange(2 * n_steps * stride + 1) * (self.dt / 2 / stride), stride


@dataclass
class SimResult:
    """Logged arrays (N samples at the log rate) plus run statistics."""

    t: np.ndarray  # (N,)
    state: np.ndarray  # (N, 12) true state
    state_dot: np.ndarray  # (N, 12)
    controls: np.ndarray  # (N, 4)
    wind: np.ndarray  # (N, 3) NED
    accel: np.ndarray  # (N, 3) body specific force
    aux: dict  # name -> (N,) arrays: v_R, k, gamma, alpha, V, power
    wall_time: float
    refreshes: int


def _check_finite(t, x, cfg: SimConfig):
    """Before the controller runs: a blown-up state must be an EnvelopeError, not a failure of
    the gain refresh deep inside scipy."""
    if not all(map(math.isfinite, x)):
        _leave(t, x, "non-finite state")
    if abs(x[3]) > cfg.max_attitude or abs(x[4]) > cfg.max_attitude:
        _leave(t, x, f"attitude beyond +-{math.degrees(cfg.max_attitude):.0f} deg")


def _leave(t, x, reason):
    state = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, x, strict=True))
    raise EnvelopeError(f"flight left the envelope at t = {t:.3f} s: {reason}; state: {state}")


def _check_airspeed(t, x, airspeed, cfg: SimConfig):
    """The envelope's airspeed range (the state was checked by _check_finite at this t)."""
    if not cfg.airspeed_range[0] <= airspeed <= cfg.airspeed_range[1]:
        _leave(t, x, f"airspeed {airspeed:.2f} m/s outside {list(cfg.airspeed_range)} m/s")


def right_hand_side(model: VehicleModel):
    """f(x, u, w, full=True) -> (x_dot, specific force, aux in AUX_NAMES order) on floats, x_dot
    alone with full=False: the flattened kernel for the analytic vehicle (same values to
    round-off, ~3x cheaper; its inflow solve starts from the last stage's root, so one kernel
    per flight), else the model's own evaluate."""
    if type(model) is VehicleModel and type(model.loads) is AnalyticLoads:
        return AnalyticRHS(model.params, warm_start=True).evaluate

    def generic(x, u, w, full=True):
        xdot, acc, aux = model.evaluate(tuple(x), u, w)
        if not full:
            return xdot
        return xdot, acc, tuple(aux[a] for a in AUX_NAMES)

    return generic


def _no_time(t):
    return None


def _no_shear(w, x):
    return w


def _sheared(shear):
    """Stage wind = time-sampled wind + shear at the stage state's altitude (-z)."""

    def local(w, x):
        s = shear(-x[11])
        return (w[0] + s[0], w[1] + s[1], w[2] + s[2])

    return local


@without_gc
def simulate(
    model: VehicleModel,
    sas: StabilityAugmentation,
    wind_half: np.ndarray,
    x0,
    n_steps: int,
    cfg: SimConfig,
    progress=None,
    wind_left=None,
    shear=None,
) -> SimResult:
    """Integrate n_steps of RK4 of the closed loop x' = f(x, u_ref - Gamma dx, w) (Eq. 17).

    The control law is part of the right-hand side, evaluated at every RK4 stage, so the
    closed loop is integrated to 4th order; Gamma's rescheduling is decided at step starts.
    wind_half: (2 n_steps + 1, 3) NED wind every dt/2 (the stages at t, t + dt/2, t + dt).
    wind_left: optional (n_steps, 3) wind at the left limit of each step's end, for the last
    stage, so a step gust at t0 is not felt by the state at t0 (defaults to wind_half[2::2]).
    shear: optional altitude-dependent wind, shear(altitude [m]) -> (3,) NED [m/s], added at
    every stage at the stage state's altitude -z (the pre-sampled wind is a function of time only).
    With a flight plan, sas.set_time(t) moves the reference to each stage's time.
    Logs every `cfg.log_every` steps, including t = 0.
    """
    start = time.perf_counter()
    if _compiles(model, sas, shear):
        logs = _compiled(model, sas, wind_half, wind_left, x0, n_steps, cfg, progress, shear)
        return _result(logs, start, sas)
    dt, every = cfg.dt, cfg.log_every
    h2, h6 = dt / 2, dt / 6
    wind = [tuple(w) for w in np.asarray(wind_half, dtype=float).tolist()]
    ends = wind[2::2] if wind_left is None else [tuple(w) for w in np.asarray(wind_left).tolist()]
    x = [float(v) for v in x0]
    f = right_hand_side(model)
    law = sas.law
    at = getattr(sas, "set_time", None) or _no_time  # a controller without a moving reference
    local = _no_shear if shear is None else _sheared(shear)
    rows, aux_rows = [], []
    for n in range(n_steps + 1):
        t = n * dt
        _check_finite(t, x, cfg)
        at(t)
        u = sas(x)  # may reschedule Gamma
        w1 = local(wind[2 * n], x)
        k1, acc, aux = f(x, u, w1)
        _check_airspeed(t, x, aux[4], cfg)
        if n % every == 0:
            rows.append((t, x, k1, u, w1, acc))
            aux_rows.append(aux)
            if progress is not None:
                progress(n)
        if n == n_steps:
            break
        wm = wind[2 * n + 1]
        at(t + h2)
        x2 = [a + h2 * b for a, b in zip(x, k1)]  # noqa: B905 (12 and 12, hot loop)
        k2 = f(x2, law(x2), local(wm, x2), False)
        x3 = [a + h2 * b for a, b in zip(x, k2)]  # noqa: B905
        k3 = f(x3, law(x3), local(wm, x3), False)
        at(t + dt)
        x4 = [a + dt * b for a, b in zip(x, k3)]  # noqa: B905
        k4 = f(x4, law(x4), local(ends[n], x4), False)
        x = [
            a + h6 * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4)  # noqa: B905
        ]
    cols = [np.asarray(c) for c in zip(*rows, strict=True)]
    return _result((*cols, np.asarray(aux_rows)), start, sas)


def _result(logs, start: float, sas) -> SimResult:
    t, state, state_dot, controls, wind, accel, aux = logs
    return SimResult(
        t=t,
        state=state,
        state_dot=state_dot,
        controls=controls,
        wind=wind,
        accel=accel,
        aux={name: aux[:, i] for i, name in enumerate(AUX_NAMES)},
        wall_time=time.perf_counter() - start,
        refreshes=sas.refreshes,
    )


# -- the compiled loop (flight/sim_loop.py) ------------------------------------------------------


def _compiles(model, sas, shear) -> bool:
    """Whether `sim_loop.run` flies this closed loop: numba there, the analytic vehicle (the
    kernel's model), the LQR of `lqr.StabilityAugmentation` itself (its law and drift test are
    what the loop repeats) and no shear or a `ShearWind`'s."""
    return (
        numba is not None
        and type(model) is VehicleModel
        and type(model.loads) is AnalyticLoads
        and type(sas) is StabilityAugmentation
        and (shear is None or isinstance(getattr(shear, "__self__", None), ShearWind))
    )


def _shear_args(shear):
    """(mode, (h_ref, exponent, ref (3), gradient (3))) of `sim_loop._wind`."""
    if shear is None:
        return sim_loop.NO_SHEAR, np.zeros(8)
    sw = shear.__self__
    if sw.gradient is not None:
        return sim_loop.LINEAR_SHEAR, np.array([sw.ref_altitude_m, 0.0, *sw.ref, *sw.gradient])
    return sim_loop.POWER_SHEAR, np.array([sw.ref_altitude_m, sw.exponent, *sw.ref, 0, 0, 0])


def _references(sas: StabilityAugmentation, n_steps: int, dt: float):
    """x_ref (3, S, 9), u_ref (3, S, 4) at each step's start, middle and end (the times the
    Python loop passes to set_time); S = 1 without a plan."""
    if sas.reference is None:
        xr, ur = np.asarray(sas.x_ref, float), np.asarray(sas.u_ref, float)
        return np.array((xr, xr, xr))[:, None], np.array((ur, ur, ur))[:, None]
    xr, ur = np.empty((3, n_steps + 1, 9)), np.empty((3, n_steps + 1, 4))
    for n in range(n_steps + 1):
        t = n * dt
        for j, tj in enumerate((t, t + dt / 2, t + dt)):
            a, b = sas.reference.at(tj)
            xr[j, n], ur[j, n] = a, b
    return xr, ur


def _compiled(model, sas, wind_half, wind_left, x0, n_steps, cfg, progress, shear, c=None):
    """`simulate` through `sim_loop.run`: the loop stops for what needs Python (a redesign, an
    envelope error, a progress update) and goes on from the same step.  c: the kernel's
    `Constants` of model.params, when the caller has them (a batch: once for all flights)."""
    dt, every, n_steps = float(cfg.dt), int(cfg.log_every), int(n_steps)  # one signature
    wind, ends, x = _loop_inputs(wind_half, wind_left, x0, n_steps)
    rows = n_steps // every + 1
    logs = (np.empty(rows), *(np.empty((rows, m)) for m in (12, 12, 4, 3, 3, len(AUX_NAMES))))
    xr, ur = _references(sas, n_steps, dt)
    c = AnalyticRHS(model.params).c if c is None else c
    lo, hi = (float(v) for v in cfg.airspeed_range)
    n, li, skip = 0, math.nan, 0
    shear_args = _shear_args(shear)
    while True:
        law = (*(np.ascontiguousarray(a, float) for a in (sas.gain, sas.x_lin, sas.scale)), xr, ur)
        loop = (float(cfg.max_attitude), lo, hi, float(sas.cfg.threshold), skip)
        pause = (n // sim_loop.PAUSE_STEPS + 1) * sim_loop.PAUSE_STEPS  # past the end: none
        args = (n, pause, n_steps, dt, every, loop, law, (wind, ends), shear_args, li)
        n, code, li, airspeed = sim_loop.run(c, x, *args, logs)
        if code == sim_loop.DONE:
            break
        skip = _after_stop(code, n, x, airspeed, sas, cfg, progress)
    sas.set_time(n_steps * dt)  # where the Python loop leaves the controller's reference
    if progress is not None:
        progress(n_steps)
    return logs


def _loop_inputs(wind_half, wind_left, x0, n_steps: int):
    """The compiled loop's wind (2 n_steps + 1, 3), ends (n_steps, 3) and state (12,) as
    contiguous float arrays, their shapes checked (the loop reads them unchecked)."""
    wind = np.ascontiguousarray(wind_half, dtype=float)
    ends = wind[2::2].copy() if wind_left is None else np.ascontiguousarray(wind_left, float)
    x = np.array(x0, dtype=float)
    for name, a, shape in (
        ("wind_half", wind, (2 * n_steps + 1, 3)),
        ("wind_left", ends, (n_steps, 3)),
        ("x0", x, (12,)),
    ):  # more wind samples than the steps read are fine (as in the Python loop)
        if (
            a.ndim != len(shape)
            or a.shape[0] < shape[0]
            or a.shape[1:] != shape[1:]
            or (name == "x0" and a.shape != shape)
        ):
            raise ValueError(
                f"simulate: {name} needs shape {shape} for {n_steps} steps, got {a.shape}"
            )
    return wind, ends, x


def _after_stop(code, n: int, x, airspeed, sas, cfg, progress) -> int:
    """What the loop stopped for at step n: a progress update, the controller's own redesign
    (scipy), or the Python loop's envelope error.  Returns the next call's skip flag (1: the
    controller's test said no, go on with the same Gamma)."""
    t = n * cfg.dt
    if code == sim_loop.PAUSE:
        if progress is not None:
            progress(n)
        return 0
    if code == sim_loop.REDESIGN:
        sas.set_time(t)
        before = sas.refreshes
        sas(x.tolist())
        return int(sas.refreshes == before)
    if code == sim_loop.AIRSPEED:
        _check_airspeed(t, x.tolist(), airspeed, cfg)
    _check_finite(t, x.tolist(), cfg)
    raise RuntimeError(f"sim_loop stopped at step {n} (code {code}); the check passed")
