"""Operating-point schedule of the rotor's reference controls and derivatives (issue 11).

The rotor networks C_iT(alpha, gamma) hold the rotor at the fixed controls they were trained at
(u_net, the 30 m/s trim: `surrogate.data`), and the paper linearises the controls and rates
about that one point.  Away from it the linearisation is biased (0.4-0.5 m/s of wind at
15-20 m/s).  Here the operating point follows the sample: at nodes V_i over the envelope the
analytic model is trimmed in level flight, and per node are stored

- u*(V): the trim controls,
- D_rate(V), D_ctrl(V): the rotor's rate and control derivatives there (`rotor_derivatives`),
- Delta(V) = C(alpha*, gamma*, u*) - C(alpha*, gamma*, u_net): what the networks miss at that
  trim because they sit at u_net.

so that C(alpha, gamma, u) ~ NN(alpha, gamma) + Delta(V) + D_ctrl(V) (u - u*(V)) + D_rate(V) w
is exact at every level trim (given the networks) and first order around it.  Between nodes a
cubic spline in V (the sample's own airspeed: gamma = V / Omega R is already a network input,
and the level trim is one curve in V) gives C^2 values, evaluated in torch (bucketize + Horner),
so the VT's autograd and the EKF's Jacobians go through it.

The table is computed from the analytic model when the estimator is built (a level trim and 14
rotor evaluations per node, ~1 s for 19 nodes) and memoised per process, keyed by the vehicle
digest, u_net and the spec: it is a function of the vehicle and the networks' u_net only, so a
second vehicle gets its own schedule with nothing to export, and there is no file to go stale.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from scipy.interpolate import CubicSpline

from .. import config as C
from ..errors import ConfigError
from ..vehicle.coefficients import rotor_coefficients, rotor_derivatives
from ..vehicle.dynamics import AnalyticLoads, VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.trim import trim_level

SPEED_RANGE = (0.0, 45.0)  # m/s, the flight envelope the schedule must cover (issue 11)


@dataclass(frozen=True)
class ScheduleSpec:
    """Validated `schedule` config block (conf/schedule/level.yaml)."""

    speeds: tuple[float, ...]  # m/s, nodes, strictly increasing, covering SPEED_RANGE
    altitude: float  # m, trim altitude (the density is constant: no effect on the table)
    derivative_step: float  # -, centred-difference step of the rotor derivatives

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str = "schedule.") -> ScheduleSpec:
        cfg = C.to_plain(cfg)
        if not isinstance(cfg, Mapping):
            raise ConfigError(prefix.rstrip("."), f"expected a mapping, got {cfg!r}")
        raw = C.get(cfg, "speeds_mps", prefix)
        if not isinstance(raw, list | tuple) or len(raw) < 4:
            raise ConfigError(f"{prefix}speeds_mps", f"expected >= 4 speeds, got {raw!r}")
        speeds = tuple(
            C.check_number(f"{prefix}speeds_mps[{i}]", v, lo=0.0) for i, v in enumerate(raw)
        )
        if any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)):
            raise ConfigError(f"{prefix}speeds_mps", f"must increase strictly, got {list(raw)}")
        if speeds[0] > SPEED_RANGE[0] or speeds[-1] < SPEED_RANGE[1]:
            raise ConfigError(
                f"{prefix}speeds_mps",
                f"must cover the envelope {list(SPEED_RANGE)} m/s, got {speeds[0]}..{speeds[-1]}",
            )
        return cls(
            speeds=speeds,
            altitude=C.number(cfg, "altitude_m", prefix, lo=0.0),
            derivative_step=C.number(
                cfg, "derivative_step", prefix, lo=0.0, hi=1e-2, strict_lo=True
            ),
        )


def default_spec() -> ScheduleSpec:
    """The shipped schedule, conf/schedule/level.yaml."""
    from omegaconf import OmegaConf

    from ..paths import CONF_DIR

    return ScheduleSpec.from_config(OmegaConf.load(CONF_DIR / "schedule" / "level.yaml"))


@dataclass(frozen=True)
class NodeValues:
    """The scheduled quantities of one level trim (numpy, float64)."""

    speed: float  # m/s
    alpha: float  # rad, trim angle of attack
    gamma: float  # -, V / (Omega R)
    controls: np.ndarray  # (4,) rad, u*(V)
    rate: np.ndarray  # (6, 3) per (p, q, r) / Omega
    control: np.ndarray  # (6, 4) per rad
    delta: np.ndarray  # (6,) C(alpha*, gamma*, u*) - C(alpha*, gamma*, u_net)


def node_values(P: VehicleParams, speed, altitude, net_controls, h, model=None) -> NodeValues:
    """Level-trim the analytic model at `speed` [m/s] and take the scheduled quantities there."""
    model = model or VehicleModel(P, AnalyticLoads(P))
    tr = trim_level(model, float(speed), float(altitude))
    alpha, gamma = float(tr.aux["alpha"]), float(tr.aux["gamma"])
    rate, ctrl = rotor_derivatives(alpha, gamma, tr.controls, P, h=h)
    a, g = (torch.tensor(v, dtype=torch.float64) for v in (alpha, gamma))

    def coeffs(u):
        return rotor_coefficients(a, g, [torch.tensor(float(c), dtype=torch.float64) for c in u], P)

    delta = (coeffs(tr.controls) - coeffs(net_controls)).numpy()
    return NodeValues(
        float(speed),
        alpha,
        gamma,
        np.asarray(tr.controls),
        np.asarray(rate),
        np.asarray(ctrl),
        delta,
    )


@dataclass(frozen=True)
class ScheduleTable:
    """Node values of every scheduled quantity, stacked along the first axis."""

    speeds: np.ndarray  # (n,) m/s
    alpha: np.ndarray  # (n,) rad
    controls: np.ndarray  # (n, 4) rad
    rate: np.ndarray  # (n, 6, 3)
    control: np.ndarray  # (n, 6, 4)
    delta: np.ndarray  # (n, 6)
    net_controls: np.ndarray  # (4,) rad, the networks' reference controls
    build_time_s: float


def build_table(P: VehicleParams, spec: ScheduleSpec, net_controls) -> ScheduleTable:
    """Trim the analytic model at every node of `spec` (level flight, zero wind)."""
    start = time.perf_counter()
    model = VehicleModel(P, AnalyticLoads(P))
    nodes = [
        node_values(P, v, spec.altitude, net_controls, spec.derivative_step, model)
        for v in spec.speeds
    ]
    return ScheduleTable(
        speeds=np.array(spec.speeds),
        alpha=np.array([n.alpha for n in nodes]),
        controls=np.stack([n.controls for n in nodes]),
        rate=np.stack([n.rate for n in nodes]),
        control=np.stack([n.control for n in nodes]),
        delta=np.stack([n.delta for n in nodes]),
        net_controls=np.asarray([float(c) for c in net_controls]),
        build_time_s=time.perf_counter() - start,
    )


class TorchSpline:
    """Cubic spline (scipy, not-a-knot) of (n, m) node values, evaluated in torch.

    Differentiable in x (C^2); x outside the nodes is clamped to the end nodes (zero slope
    there: the table is the envelope, beyond it nothing is known).
    """

    def __init__(self, x: np.ndarray, y: np.ndarray):
        sp = CubicSpline(x, y, axis=0, bc_type="not-a-knot")
        self.knots = torch.as_tensor(x, dtype=torch.float64)
        self.inner = self.knots[1:-1].contiguous()
        # (n-1, 4, m): per interval, the cubic's coefficients, highest power first
        self.coef = torch.as_tensor(np.moveaxis(sp.c, 0, 1), dtype=torch.float64).contiguous()
        self.lo, self.hi = float(x[0]), float(x[-1])

    def __call__(self, x: torch.Tensor, channels=None) -> torch.Tensor:
        """(..., m) values at x (...,); `channels`: a LongTensor of columns to evaluate."""
        xc = x.clamp(self.lo, self.hi)
        i = torch.bucketize(xc.detach(), self.inner, right=True)
        t = (xc - self.knots[i]).unsqueeze(-1)
        c = self.coef if channels is None else self.coef[..., channels]
        c = c[i]  # (..., 4, m)
        return ((c[..., 0, :] * t + c[..., 1, :]) * t + c[..., 2, :]) * t + c[..., 3, :]


def _packed(table: ScheduleTable) -> np.ndarray:
    """Per node the combinations the loads need, (n, 54): the flow-part offset
    a = Delta - cyc, the body-fixed offset c = cyc - D_ctrl u*, D_rate (3x6), D_ctrl (4x6),
    where cyc = D_ctrl[:, :2] u*[:2] are the trim cyclic's loads (body-fixed, `NetworkLoads`)."""
    ctrl, u = table.control, table.controls
    cyc = np.einsum("nij,nj->ni", ctrl[:, :, :2], u[:, :2])
    a = table.delta - cyc
    c = cyc - np.einsum("nij,nj->ni", ctrl, u)
    rate_t = np.swapaxes(table.rate, 1, 2).reshape(len(u), 18)  # (n, 3, 6): input-major
    ctrl_t = np.swapaxes(ctrl, 1, 2).reshape(len(u), 24)  # (n, 4, 6)
    return np.concatenate([a, c, rate_t, ctrl_t], 1)


def _channels(rows) -> torch.Tensor:
    rows = list(rows)
    idx = list(rows) + [6 + r for r in rows]
    idx += [12 + 6 * j + r for j in range(3) for r in rows]
    idx += [30 + 6 * j + r for j in range(4) for r in rows]
    return torch.tensor(idx, dtype=torch.long)


class OperatingSchedule:
    """The scheduled rotor terms at each sample's airspeed, in torch (see module doc)."""

    def __init__(self, table: ScheduleTable):
        self.table = table
        self.spline = TorchSpline(table.speeds, _packed(table))
        self.range = (self.spline.lo, self.spline.hi)
        self._channels = {}

    def terms(self, V: torch.Tensor, rows=(0, 1, 2, 3, 4, 5)):
        """At airspeed V (...,) [m/s], for the coefficient rows `rows` (r of them):
        a (..., r) flow-part offset, c (..., r) body-fixed offset, D_rate (..., 3, r) per
        (p, q, r)/Omega, D_ctrl (..., 4, r) per rad.  Rotor coefficients are then
        to_body(NN + a) + rates/Omega @ D_rate + controls @ D_ctrl + c."""
        rows = tuple(rows)
        if rows not in self._channels:
            self._channels[rows] = None if rows == tuple(range(6)) else _channels(rows)
        y = self.spline(V, self._channels[rows])
        r = len(rows)
        a, c = y[..., :r], y[..., r : 2 * r]
        rate = y[..., 2 * r : 5 * r].unflatten(-1, (3, r))
        ctrl = y[..., 5 * r :].unflatten(-1, (4, r))
        return a, c, rate, ctrl

    def values(self, V) -> dict:
        """The scheduled quantities themselves at V (numpy, for checks): controls (..., 4),
        rate (..., 6, 3), control (..., 6, 4), delta (..., 6), by the same cubic spline."""
        t = self.table
        out = {}
        for name in ("controls", "rate", "control", "delta", "alpha"):
            y = getattr(t, name)
            sp = CubicSpline(t.speeds, y.reshape(len(t.speeds), -1), axis=0, bc_type="not-a-knot")
            v = np.clip(np.asarray(V, dtype=float), *self.range)
            out[name] = sp(v).reshape(np.shape(v) + y.shape[1:])
        return out


_CACHE: dict = {}


def operating_schedule(
    P: VehicleParams, net_controls, spec: ScheduleSpec | None = None
) -> OperatingSchedule:
    """The schedule of vehicle P for networks trained at `net_controls` (memoised)."""
    spec = spec or default_spec()
    u = tuple(float(c) for c in net_controls)
    if not all(math.isfinite(c) for c in u) or len(u) != 4:
        raise ConfigError("controls_ref", f"expected 4 finite controls, got {u}")
    key = (P.digest(), u, spec)
    if key not in _CACHE:
        _CACHE[key] = OperatingSchedule(build_table(P, spec, u))
    return _CACHE[key]
