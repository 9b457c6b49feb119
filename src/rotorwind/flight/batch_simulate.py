"""Closed-loop simulation of B flights at once (ensembles, Monte Carlo; issue 14).

The same closed loop as `flight.simulate.simulate`: x' = f(x, u_ref - Gamma dx, w) through
`vehicle.dynamics.VehicleModel` (the same RHS, here on (B, 12) float64 tensors), the law
evaluated at every RK4 stage, the same wind arrays (half-step samples and left limits).  Each
flight keeps its own `StabilityAugmentation`: the refresh rule runs per flight at step starts
on that flight's state (the same decision as the single-flight loop, with scipy's design), and
the gains of all flights are stacked for the stages.  A plan's moving reference is taken from
each controller's `set_time`.  Altitude shear is not supported here (refused).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import torch

from ..errors import ConfigError, EnvelopeError
from ..gcpause import without_gc
from ..vehicle.dynamics import VehicleModel
from .lqr import N_REG
from .simulate import SimConfig

AUX = ("v_R", "k", "gamma", "alpha", "V", "power")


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


class _Controllers:
    """B controllers' references and gains as stacked tensors, updated where they change."""

    def __init__(self, sases):
        self.sases = list(sases)
        self.scale = torch.tensor(np.stack([s.scale for s in self.sases]))  # (B, 9)
        self.threshold = torch.tensor([s.cfg.threshold for s in self.sases])  # (B,)
        self._stack()

    def _stack(self):
        self.gain = torch.tensor(np.stack([s.gain for s in self.sases]))  # (B, 4, 9)
        self.x_lin = torch.tensor(np.stack([s.x_lin for s in self.sases]))  # (B, 9)
        self._refs()

    def _refs(self):
        self.x_ref = torch.tensor(np.stack([s.x_ref for s in self.sases]))  # (B, 9)
        self.u_ref = torch.tensor(np.stack([s.u_ref for s in self.sases]))  # (B, 4)

    def set_time(self, t: float):
        if any(s.reference is not None for s in self.sases):
            for s in self.sases:
                s.set_time(t)
            self._refs()

    def law(self, x: torch.Tensor) -> torch.Tensor:
        """u = u_ref - Gamma (x - x_ref) per flight, (B, 4)."""
        dx = (x[:, :N_REG] - self.x_ref).unsqueeze(-1)
        return self.u_ref - (self.gain @ dx).squeeze(-1)

    def step_start(self, x: torch.Tensor) -> torch.Tensor:
        """Each controller's refresh rule at its own state, then the law (as `sas(x)`): the
        drift test for all flights at once; only a flight past it goes through its own
        controller (which repeats the test and redesigns Gamma with scipy)."""
        drift = ((x[:, :N_REG] - self.x_lin).abs() / self.scale).amax(-1)
        due = torch.nonzero(drift > self.threshold * (1 - 1e-9)).flatten().tolist()
        changed = False
        for i in due:  # the 1e-9 margin: the controller's own test decides at the boundary
            before = self.sases[i].refreshes
            self.sases[i](tuple(x[i].tolist()))
            changed |= self.sases[i].refreshes != before
        if changed:
            self._stack()
        return self.law(x)


def _check(t: float, x: torch.Tensor, V: torch.Tensor, cfg: SimConfig):
    """The single simulator's envelope checks, per flight."""
    bad = ~torch.isfinite(x).all(-1)
    bad |= (x[:, 3].abs() > cfg.max_attitude) | (x[:, 4].abs() > cfg.max_attitude)
    if V is not None:
        bad |= (V < cfg.airspeed_range[0]) | (V > cfg.airspeed_range[1])
    if bool(bad.any()):
        i = int(torch.nonzero(bad)[0, 0])
        raise EnvelopeError(
            f"flight {i} of the batch left the envelope at t = {t:.3f} s "
            f"(non-finite state, attitude beyond +-{math.degrees(cfg.max_attitude):.0f} deg or "
            f"airspeed outside {list(cfg.airspeed_range)} m/s): state {x[i].tolist()}"
        )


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
) -> BatchSimResult:
    """RK4 of B closed loops at once; wind_half (B, 2 n_steps + 1, 3), x0 (B, 12), wind_left
    (B, n_steps, 3) or None (then wind_half[:, 2::2]); one controller per flight in `sases`."""
    if shear is not None:
        raise ConfigError("case.wind.shear", "the batched simulator has no altitude shear")
    start = time.perf_counter()
    dt, every = cfg.dt, cfg.log_every
    wh = torch.as_tensor(np.asarray(wind_half, dtype=float))
    ends = wh[:, 2::2] if wind_left is None else torch.as_tensor(np.asarray(wind_left, float))
    x = torch.as_tensor(np.asarray(x0, dtype=float)).clone()
    if wh.shape[0] != x.shape[0] or len(sases) != x.shape[0]:
        raise ConfigError("batch", "wind, initial states and controllers must have B rows each")
    ctl = _Controllers(sases)
    rows, aux_rows = [], []
    for n in range(n_steps + 1):
        t = n * dt
        _check(t, x, None, cfg)  # before the controllers see it, as the single loop does
        ctl.set_time(t)
        u = ctl.step_start(x)
        w1 = wh[:, 2 * n]
        k1, acc, aux = model.evaluate(x, u, w1)
        _check(t, x, aux["V"], cfg)
        if n % every == 0:
            rows.append((x, k1, u, w1, acc))
            aux_rows.append(torch.stack([aux[a] for a in AUX], -1))
        if n == n_steps:
            break
        wm = wh[:, 2 * n + 1]
        ctl.set_time(t + dt / 2)
        x2 = x + dt / 2 * k1
        k2 = model.rhs(x2, ctl.law(x2), wm)
        x3 = x + dt / 2 * k2
        k3 = model.rhs(x3, ctl.law(x3), wm)
        ctl.set_time(t + dt)
        x4 = x + dt * k3
        k4 = model.rhs(x4, ctl.law(x4), ends[:, n])
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    cols = [torch.stack(c, 1).numpy() for c in zip(*rows, strict=True)]
    aux_arr = torch.stack(aux_rows, 1).numpy()
    return BatchSimResult(
        t=np.arange(len(rows)) * dt * every,
        state=cols[0],
        state_dot=cols[1],
        controls=cols[2],
        wind=cols[3],
        accel=cols[4],
        aux={a: aux_arr[..., i] for i, a in enumerate(AUX)},
        wall_time=time.perf_counter() - start,
        refreshes=[s.refreshes for s in ctl.sases],
    )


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
    times = np.arange(2 * n_steps + 1) * (sim.dt / 2)
    wind = build_wind(case.wind, case.speed, case.altitude)
    if wind.shear is not None:
        raise ConfigError("case.wind.shear", "the batched simulator has no altitude shear")
    halves, lefts = [], []
    for i in range(n_flights):
        rng = np.random.default_rng(np.random.SeedSequence(case.seed + i).spawn(2)[0])
        halves.append(wind.sample(times, rng))
        lefts.append(halves[-1][2::2] + left_limit_correction(wind, n_steps, sim.dt))
    sases = [copy.deepcopy(sas) for _ in range(n_flights)]
    x0 = np.tile(np.asarray(trim.state, dtype=float), (n_flights, 1))
    return model, sases, np.stack(halves), x0, n_steps, sim, np.stack(lefts)
