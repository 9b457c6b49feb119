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
from ..vehicle.dynamics import STATE_NAMES, VehicleModel
from .lqr import StabilityAugmentation


@dataclass(frozen=True)
class SimConfig:
    dt: float  # s, RK4 step
    log_every: int  # internal steps per logged sample
    max_attitude: float  # rad
    airspeed_range: tuple[float, float]  # m/s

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
        return cls(
            dt,
            every,
            config.number(cfg, "max_attitude_deg", prefix, lo=0.0, hi=90.0) * DEG,
            (lo, hi),
        )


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


def _axpy(x, k, h):
    return tuple(a + h * b for a, b in zip(x, k, strict=True))


def _check_finite(t, x, cfg: SimConfig):
    """Before the controller runs: a blown-up state must be an EnvelopeError, not a failure of
    the gain refresh deep inside scipy."""
    if not all(math.isfinite(v) for v in x):
        _leave(t, x, "non-finite state")
    if abs(x[3]) > cfg.max_attitude or abs(x[4]) > cfg.max_attitude:
        _leave(t, x, f"attitude beyond +-{math.degrees(cfg.max_attitude):.0f} deg")


def _leave(t, x, reason):
    state = ", ".join(f"{n}={v:.4g}" for n, v in zip(STATE_NAMES, x, strict=True))
    raise EnvelopeError(f"flight left the envelope at t = {t:.3f} s: {reason}; state: {state}")


def _check_envelope(t, x, airspeed, cfg: SimConfig):
    reason = None
    if not all(math.isfinite(v) for v in x):
        reason = "non-finite state"
    elif abs(x[3]) > cfg.max_attitude or abs(x[4]) > cfg.max_attitude:
        reason = f"attitude beyond +-{math.degrees(cfg.max_attitude):.0f} deg"
    elif not cfg.airspeed_range[0] <= airspeed <= cfg.airspeed_range[1]:
        reason = f"airspeed {airspeed:.2f} m/s outside {list(cfg.airspeed_range)} m/s"
    if reason:
        _leave(t, x, reason)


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
    dt, every = cfg.dt, cfg.log_every
    wind = [tuple(w) for w in np.asarray(wind_half, dtype=float).tolist()]
    ends = wind[2::2] if wind_left is None else [tuple(w) for w in np.asarray(wind_left).tolist()]
    x = tuple(float(v) for v in x0)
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
        k1, acc, aux = model.evaluate(x, u, w1)
        _check_envelope(t, x, aux["V"], cfg)
        if n % every == 0:
            rows.append((t, x, k1, u, w1, acc))
            aux_rows.append(
                (aux["v_R"], aux["k"], aux["gamma"], aux["alpha"], aux["V"], aux["power"])
            )
            if progress is not None:
                progress(n)
        if n == n_steps:
            break
        wm = wind[2 * n + 1]
        at(t + dt / 2)
        x2 = _axpy(x, k1, dt / 2)
        k2 = model.rhs(x2, law(x2), local(wm, x2))
        x3 = _axpy(x, k2, dt / 2)
        k3 = model.rhs(x3, law(x3), local(wm, x3))
        at(t + dt)
        x4 = _axpy(x, k3, dt)
        k4 = model.rhs(x4, law(x4), local(ends[n], x4))
        x = tuple(
            a + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
            for a, b1, b2, b3, b4 in zip(x, k1, k2, k3, k4, strict=True)
        )
    cols = list(zip(*rows, strict=True))
    aux_arr = np.asarray(aux_rows)
    return SimResult(
        t=np.asarray(cols[0]),
        state=np.asarray(cols[1]),
        state_dot=np.asarray(cols[2]),
        controls=np.asarray(cols[3]),
        wind=np.asarray(cols[4]),
        accel=np.asarray(cols[5]),
        aux={
            name: aux_arr[:, i]
            for i, name in enumerate(("v_R", "k", "gamma", "alpha", "V", "power"))
        },
        wall_time=time.perf_counter() - start,
        refreshes=sas.refreshes,
    )
