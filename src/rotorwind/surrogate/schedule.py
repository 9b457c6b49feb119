"""Operating-point schedule of the rotor's reference controls and derivatives (issue 11).

The rotor networks C_iT(alpha, gamma) hold the rotor at the fixed controls they were trained at
(u_net, the 30 m/s trim: `surrogate.data`), and the paper linearises the controls and rates
about that one point.  Away from it the linearisation is biased (0.4-0.5 m/s of wind at
15-20 m/s).  Here the operating point follows the sample.  The analytic model is trimmed in
steady straight flight at airspeed nodes V_i and, per node, at a few climb rates c_ij (air-
relative; |c| <= min(climb_max, V sin(path_angle_max))); at each trim are stored

- u*: the trim controls,
- D_rate, D_ctrl: the rotor's rate and control derivatives there (`rotor_derivatives`),
- Delta = C(alpha*, gamma*, u*) - R(alpha*, gamma*): what the rotor coefficients R of the
  coefficient set miss at that trim (R = the networks at u_net; `delta_against: analytic`
  uses the analytic model at u_net instead of the networks, leaving the surrogate error in),

so that C(alpha, gamma, u) ~ R(alpha, gamma) + Delta + D_ctrl (u - u*) + D_rate w is exact at
every tabulated trim and first order around it.  The schedule is a function of the sample's
airspeed V and angle of attack alpha, both computed from the air-relative velocity (the load
model sees no attitude): per node a polynomial in d_alpha = alpha - alpha*_level(V) through the
climb trims (a climb at c changes alpha by about -c/V), and a cubic spline in V of everything,
evaluated in torch, so the VT's autograd and the EKF's Jacobians go through it (the loads'
terms per speed interval as one small matrix product, `OperatingSchedule.terms`).  d_alpha is
clamped to the climbs tabulated at that speed.  With `climb_points: 1` the schedule is the
level trims in V alone.

Sideslip (`sideslip: wind_frame`): the rotor model is axisymmetric about z (both rotors, one
inflow, hubs on the axis), so its loads at horizontal sideslip beta_h are those at zero
sideslip with the rates (p, q) and the cyclic (dA, dB) turned by -beta_h, turned back by
beta_h: a steady trim at sideslip beta is the beta = 0 trim turned by beta (controls, Delta and
derivatives, measured to 1e-13, `turn`, tests/test_schedule_sideslip.py).  So the table needs
no sideslip trims: `terms` takes the linearisation in the in-plane wind frame and turns its
loads to body axes: exact in beta (each body-axis quantity is cos beta, even, times one
wind-frame quantity plus sin beta, odd, times another), and identical to the body-axis terms
at beta = 0.  `body_fixed` keeps the trim
cyclic's and the deviations' loads fixed in body axes, right at beta = 0 only: in a 5 m/s
crosswind at 30 m/s (beta ~ 9 deg) its rotor roll and yaw moments are off by +0.15 and
-0.22 N m, and the moment-equation estimators carried ~0.013 m/s of v_g bias per m/s of
crosswind (issue 11).

The table is computed from the analytic model when the estimator is built (one trim and 14
rotor evaluations per point, ~0.05 s each) and memoised per process: it is a function of the
vehicle, the coefficient set and the spec only, so a second vehicle gets its own schedule with
nothing to export, and there is no file to go stale.
"""

from __future__ import annotations

import dataclasses
import math
import time
import weakref
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch
from scipy.interpolate import CubicSpline

from .. import config
from ..errors import ConfigError, TrimError
from ..vehicle.coefficients import rotor_coefficients, rotor_derivatives, rotor_scales
from ..vehicle.dynamics import (
    AnalyticLoads,
    VehicleModel,
    attitude_trig,
    rotation_body_to_ned,
    wind_in_body,
)
from ..vehicle.params import VehicleParams
from ..vehicle.rotor import coaxial_loads
from ..vehicle.trim import trim_level

SPEED_RANGE = (0.0, 45.0)  # m/s, the flight envelope the schedule must cover (issue 11)
DELTA_AGAINST = ("coefficient_set", "analytic")
SIDESLIP = ("wind_frame", "body_fixed")


@dataclass(frozen=True)
class ScheduleSpec:
    """Validated `schedule` config block (conf/schedule/level.yaml)."""

    speeds: tuple[float, ...]  # m/s, nodes, strictly increasing, covering SPEED_RANGE
    altitude: float  # m, trim altitude (the density is constant: no effect on the table)
    derivative_step: float  # -, centred-difference step of the rotor derivatives
    climb_points: int  # odd: trims per speed node, symmetric in climb rate (1: level only)
    climb_max: float  # m/s, largest tabulated |climb rate|
    path_angle_max: float  # rad, largest tabulated |flight-path angle| (caps |c| at low V)
    delta_against: str  # what Delta corrects: the coefficient set's rotor, or analytic at u_net
    sideslip: str = "wind_frame"  # how the terms turn with beta_h (SIDESLIP; module doc)

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str = "schedule.") -> ScheduleSpec:
        cfg = config.to_plain(cfg)
        if not isinstance(cfg, Mapping):
            raise ConfigError(prefix.rstrip("."), f"expected a mapping, got {cfg!r}")
        raw = config.get(cfg, "speeds_mps", prefix)
        if not isinstance(raw, list | tuple) or len(raw) < 4:
            raise ConfigError(f"{prefix}speeds_mps", f"expected >= 4 speeds, got {raw!r}")
        speeds = tuple(
            config.check_number(f"{prefix}speeds_mps[{i}]", v, lo=0.0) for i, v in enumerate(raw)
        )
        if any(b <= a for a, b in zip(speeds, speeds[1:], strict=False)):
            raise ConfigError(f"{prefix}speeds_mps", f"must increase strictly, got {list(raw)}")
        if speeds[0] > SPEED_RANGE[0] or speeds[-1] < SPEED_RANGE[1]:
            raise ConfigError(
                f"{prefix}speeds_mps",
                f"must cover the envelope {list(SPEED_RANGE)} m/s, got {speeds[0]}..{speeds[-1]}",
            )
        m = config.get(cfg, "climb_points", prefix)
        if isinstance(m, bool) or not isinstance(m, int) or m < 1 or m % 2 == 0:
            raise ConfigError(f"{prefix}climb_points", f"expected an odd integer >= 1, got {m!r}")
        against = config.get(cfg, "delta_against", prefix)
        if against not in DELTA_AGAINST:
            raise ConfigError(f"{prefix}delta_against", f"one of {DELTA_AGAINST}, got {against!r}")
        sideslip = config.get(cfg, "sideslip", prefix)
        if sideslip not in SIDESLIP:
            raise ConfigError(f"{prefix}sideslip", f"one of {SIDESLIP}, got {sideslip!r}")
        return cls(
            speeds=speeds,
            altitude=config.number(cfg, "altitude_m", prefix, lo=0.0),
            derivative_step=config.number(
                cfg, "derivative_step", prefix, lo=0.0, hi=1e-2, strict_lo=True
            ),
            climb_points=m,
            climb_max=config.number(cfg, "climb_max_mps", prefix, lo=0.0, hi=20.0),
            path_angle_max=math.radians(
                config.number(cfg, "path_angle_max_deg", prefix, lo=0.0, hi=45.0)
            ),
            delta_against=against,
            sideslip=sideslip,
        )

    def climbs(self, speed: float) -> np.ndarray:
        """The tabulated climb rates [m/s] at airspeed `speed`, symmetric, level in the middle."""
        top = min(self.climb_max, speed * math.sin(self.path_angle_max))
        return top * np.linspace(-1.0, 1.0, self.climb_points) if self.climb_points > 1 else [0.0]


def default_spec() -> ScheduleSpec:
    """The shipped schedule, conf/schedule/level.yaml."""
    from omegaconf import OmegaConf

    from ..paths import CONF_DIR

    return ScheduleSpec.from_config(OmegaConf.load(CONF_DIR / "schedule" / "level.yaml"))


@dataclass(frozen=True)
class TrimPoint:
    """The scheduled quantities of one steady trim (numpy, float64), in body axes: at zero
    sideslip (every table trim) the body and in-plane wind frames coincide."""

    speed: float  # m/s, airspeed
    climb: float  # m/s, air-relative climb rate
    alpha: float  # rad, trim angle of attack
    gamma: float  # -, V / (Omega R)
    controls: np.ndarray  # (4,) rad, u*
    rate: np.ndarray  # (6, 3) per (p, q, r) / Omega
    control: np.ndarray  # (6, 4) per rad
    coeffs: np.ndarray  # (6,) analytic rotor coefficients at the trim
    coeffs_net: np.ndarray  # (6,) rot_beta of the analytic rotor at (alpha*, gamma*, u_net)
    beta: float = 0.0  # rad, horizontal sideslip beta_h of the trim


def trim_point(P: VehicleParams, speed, climb, altitude, net_controls, h, model=None, beta=0.0):
    """Trim the analytic model in steady straight flight at airspeed `speed` [m/s] climbing at
    `climb` [m/s] with horizontal sideslip `beta` [rad] and take the scheduled quantities there
    (body axes; `beta` != 0: the check of the sideslip rotation, `sideslip_trim`)."""
    model = model or VehicleModel(P, AnalyticLoads(P))
    c = float(climb)
    if beta != 0.0:
        return _sideslip_point(P, model, float(speed), c, float(beta), altitude, net_controls, h)
    tr = _trim(model, float(speed), c, float(altitude))
    alpha, gamma = float(tr.aux["alpha"]), float(tr.aux["gamma"])
    rate, ctrl = rotor_derivatives(alpha, gamma, tr.controls, P, h=h)
    a, g = (torch.tensor(v, dtype=torch.float64) for v in (alpha, gamma))

    def coeffs(u):
        return rotor_coefficients(
            a, g, [torch.tensor(float(v), dtype=torch.float64) for v in u], P
        ).numpy()

    u = np.asarray(tr.controls)
    return TrimPoint(float(speed), c, alpha, gamma, u, rate, ctrl, coeffs(u), coeffs(net_controls))


def delta_of(point: TrimPoint, coefs, against: str) -> np.ndarray:
    """Delta at one trim: analytic at the trim minus the coefficient set's rotor there (turned
    by the trim's sideslip, as the loads turn it)."""
    if against == "analytic":
        return point.coeffs - point.coeffs_net
    a, g = (torch.tensor([v], dtype=torch.float64) for v in (point.alpha, point.gamma))
    with torch.no_grad():
        return point.coeffs - turn(point.beta)[0] @ coefs.rotor(a, g)[0].numpy()


def turn(beta):
    """(R6 (6, 6), T3 (3, 3), T4 (4, 4)): wind frame -> body axes by the sideslip beta [rad]
    of the six coefficients (forces and moments turn in x-y), of the rates (p, q, r) and of
    the controls (dA, dB, dC, dP) (the cyclic (dA, dB) tilts the swash plate about (x, y) as
    (p, q) turn the body: `rotor_pitch`'s mixing, one tilt for both rotors)."""
    c, s = math.cos(beta), math.sin(beta)
    R2 = np.array([[c, -s], [s, c]])
    R6, T3, T4 = np.eye(6), np.eye(3), np.eye(4)
    R6[:2, :2] = R6[3:5, 3:5] = T3[:2, :2] = T4[:2, :2] = R2
    return R6, T3, T4


def body_rotor_coefficients(ur, vr, wr, controls, P: VehicleParams, rates=(0.0, 0.0, 0.0)):
    """(6,) analytic rotor coefficients in body axes (Eq. 5 convention) at the body
    air-relative velocity (ur, vr, wr) [m/s], controls [rad] and rates [rad/s] (floats)."""
    (X, Y, Z, L, M, N), _, _ = coaxial_loads(ur, vr, wr, *rates, *controls, P.rotor, P.rho)
    fs, ms = rotor_scales(P)
    return np.array([-X / fs, -Y / fs, -Z / fs, L / ms, M / ms, N / ms], dtype=float)


def sideslip_trim(model, speed: float, climb: float, beta: float, altitude: float, tol=1e-12):
    """Steady straight trim heading north at airspeed `speed`, air-relative climb `climb`
    [m/s] and horizontal sideslip beta_h = `beta` [rad]: a crosswind sets the air-relative
    track chi, found by the secant method on beta_h(chi) (near the identity: the body tilts
    toward the flow).  Returns (trim, (ur, vr, wr) body air-relative velocity, wind (NED))."""
    vh = math.sqrt(max(speed * speed - climb * climb, 0.0))

    def at(chi):
        wind = (0.0, -vh * math.sin(chi), float(climb))
        tr = trim_level(model, vh * math.cos(chi), altitude, wind)
        x = tr.state
        wb = wind_in_body(rotation_body_to_ned(attitude_trig(x[3], x[4], x[5])), *wind)
        air = tuple(float(x[i] - wb[i]) for i in range(3))
        return math.atan2(air[1], air[0]), (tr, air, wind)

    prev = None
    chi = beta
    for _ in range(12):
        b, out = at(chi)
        if abs(b - beta) < tol:
            return out
        slope = 1.0 if prev is None or prev[1] == b else (chi - prev[0]) / (b - prev[1])
        prev, chi = (chi, b), chi + slope * (beta - b)
    raise TrimError(
        f"sideslip trim at {speed} m/s, beta {beta} rad: beta_h missed by {b - beta:.1e}"
    )


def _sideslip_point(P, model, speed, climb, beta, altitude, net_controls, h) -> TrimPoint:
    """TrimPoint of a direct sideslip trim: body-axis derivatives by the centred differences
    of `rotor_derivatives` (same steps) on the body-axis rotor loads."""
    tr, (ur, vr, wr), _ = sideslip_trim(model, speed, climb, beta, float(altitude))
    u = np.asarray(tr.controls, dtype=float)
    om = P.rotor.omega

    def coeffs(ctrl, rates=(0.0, 0.0, 0.0)):
        return body_rotor_coefficients(ur, vr, wr, ctrl, P, rates)

    eye = np.eye(4)
    rate = np.stack(
        [
            (coeffs(u, h * om * eye[j, :3]) - coeffs(u, -h * om * eye[j, :3])) / (2 * h)
            for j in range(3)
        ],
        -1,
    )
    control = np.stack(
        [(coeffs(u + h * eye[j]) - coeffs(u - h * eye[j])) / (2 * h) for j in range(4)], -1
    )
    alpha, gamma = float(tr.aux["alpha"]), float(tr.aux["gamma"])
    a, g = (torch.tensor(v, dtype=torch.float64) for v in (alpha, gamma))
    net = [torch.tensor(float(c), dtype=torch.float64) for c in net_controls]
    c_net = turn(beta)[0] @ rotor_coefficients(a, g, net, P).numpy()
    return TrimPoint(speed, climb, alpha, gamma, u, rate, control, coeffs(u), c_net, beta)


@dataclass(frozen=True)
class ScheduleTable:
    """Every trim of the schedule, (n speeds, m climbs) first."""

    speeds: np.ndarray  # (n,) m/s
    climbs: np.ndarray  # (n, m) m/s
    alpha: np.ndarray  # (n, m) rad
    controls: np.ndarray  # (n, m, 4) rad
    rate: np.ndarray  # (n, m, 6, 3)
    control: np.ndarray  # (n, m, 6, 4)
    delta: np.ndarray  # (n, m, 6)
    net_controls: np.ndarray  # (4,) rad, the coefficient set's reference controls
    build_time_s: float

    @property
    def level(self) -> int:
        return self.climbs.shape[1] // 2


_TRIMS: dict = {}


def _trim(model, speed: float, climb: float, altitude: float):
    # A uniform downdraft c with ground speed sqrt(V^2 - c^2) level is the air-relative climb.
    ground = math.sqrt(max(speed * speed - climb * climb, 0.0))
    return trim_level(model, ground, altitude, (0.0, 0.0, float(climb)))


def batched_points(P: VehicleParams, trims, net_controls, h: float) -> list:
    """TrimPoints of many trims with one batched rotor evaluation (16 per trim: the trim, u_net,
    and the centred differences of `rotor_derivatives`, same steps)."""
    n = len(trims)
    alpha = torch.tensor([float(t.aux["alpha"]) for t in trims], dtype=torch.float64)
    gamma = torch.tensor([float(t.aux["gamma"]) for t in trims], dtype=torch.float64)
    u0 = torch.tensor([t.controls for t in trims], dtype=torch.float64)  # (n, 4)
    ctrl = u0.unsqueeze(1).repeat(1, 16, 1)
    ctrl[:, 1] = torch.tensor([float(c) for c in net_controls], dtype=torch.float64)
    rates = torch.zeros(n, 16, 3, dtype=torch.float64)
    om = P.rotor.omega
    for j in range(3):  # columns 2..7: rate j high, low
        rates[:, 2 + 2 * j, j], rates[:, 3 + 2 * j, j] = h * om, -h * om
    for j in range(4):  # columns 8..15: control j high, low
        ctrl[:, 8 + 2 * j, j] = u0[:, j] + h
        ctrl[:, 9 + 2 * j, j] = u0[:, j] - h
    y = rotor_coefficients(
        alpha[:, None].expand(n, 16),
        gamma[:, None].expand(n, 16),
        list(ctrl.unbind(-1)),
        P,
        list(rates.unbind(-1)),
    ).numpy()  # (n, 16, 6)
    rate = np.stack([(y[:, 2 + 2 * j] - y[:, 3 + 2 * j]) / (2 * h) for j in range(3)], -1)
    control = np.stack([(y[:, 8 + 2 * j] - y[:, 9 + 2 * j]) / (2 * h) for j in range(4)], -1)
    return [
        TrimPoint(
            float(t.aux["V"]),
            0.0,  # climb: set by the caller, which knows it
            float(alpha[i]),
            float(gamma[i]),
            np.asarray(t.controls),
            rate[i],
            control[i],
            y[i, 0],
            y[i, 1],
        )
        for i, t in enumerate(trims)
    ]


def trim_points(P: VehicleParams, spec: ScheduleSpec, net_controls) -> list:
    """All trims of the spec, [speed][climb] (memoised per vehicle, u_net and spec)."""
    u = tuple(float(c) for c in net_controls)
    key = (P.digest(), u, spec.speeds, spec.altitude, spec.derivative_step, spec.climb_points)
    key += (spec.climb_max, spec.path_angle_max)
    if key not in _TRIMS:
        model = VehicleModel(P, AnalyticLoads(P))
        grid = [(v, float(c)) for v in spec.speeds for c in spec.climbs(v)]
        unique = sorted(set(grid))  # the hover node's climbs are all level
        trims = [_trim(model, v, c, spec.altitude) for v, c in unique]
        pts = batched_points(P, trims, u, spec.derivative_step)
        by = {
            vc: dataclasses.replace(p, speed=vc[0], climb=vc[1])
            for vc, p in zip(unique, pts, strict=True)
        }
        m = spec.climb_points
        _TRIMS[key] = [
            [by[vc] for vc in grid[i * m : (i + 1) * m]] for i in range(len(spec.speeds))
        ]
    return _TRIMS[key]


def build_table(P: VehicleParams, spec: ScheduleSpec, coefs) -> ScheduleTable:
    """Trim the analytic model at every point of `spec`; Delta against `coefs`' rotor."""
    start = time.perf_counter()
    pts = trim_points(P, spec, coefs.controls_ref.tolist())

    def stack(fn):
        return np.array([[fn(p) for p in row] for row in pts])

    return ScheduleTable(
        speeds=np.array(spec.speeds),
        climbs=stack(lambda p: p.climb),
        alpha=stack(lambda p: p.alpha),
        controls=stack(lambda p: p.controls),
        rate=stack(lambda p: p.rate),
        control=stack(lambda p: p.control),
        delta=stack(lambda p: delta_of(p, coefs, spec.delta_against)),
        net_controls=np.asarray(coefs.controls_ref.tolist()),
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
        self._subsets = {}

    def _tables(self, channels):
        """Per power, the (n-1, k) coefficients of the wanted channels (cached, contiguous):
        four index_selects give contiguous (N, k) blocks for Horner's rule (one gather of all
        four powers, sliced, was ~5x slower for 74 channels: strided passes over MBs)."""
        if channels not in self._subsets:
            c = self.coef if channels is None else self.coef[..., list(channels)]
            self._subsets[channels] = [c[:, p].contiguous() for p in range(4)]
        return self._subsets[channels]

    def __call__(self, x: torch.Tensor, channels=None) -> torch.Tensor:
        """(..., m) values at x (...,); `channels`: a tuple of the columns to evaluate."""
        xc = x.clamp(self.lo, self.hi)
        i = torch.bucketize(xc.detach(), self.inner, right=True)
        t = (xc - self.knots[i]).reshape(-1, 1)
        i = i.reshape(-1)
        c3, c2, c1, c0 = (torch.index_select(c, 0, i) for c in self._tables(channels))
        y = ((c3 * t + c2) * t + c1) * t + c0
        return y.reshape(*x.shape, y.shape[-1])


def _poly_through(d: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(m, K) coefficients (power 0 first) of the degree m-1 polynomial through (d_j, y_j),
    d = 0 at the level trim j0 = m // 2; at a node where the d_j coincide (hover: no flow,
    alpha does not matter) the constant."""
    m, j0 = len(d), len(d) // 2
    out = np.zeros((m, y.shape[1]))
    out[0] = y[j0]  # the level trim's values exactly (d = 0 there)
    if m == 1 or np.ptp(d) < 1e-9:
        return out
    others = [j for j in range(m) if j != j0]
    V = np.vander(d[others], m, increasing=True)[:, 1:]
    out[1:] = np.linalg.solve(V, y[others] - y[j0])
    return out


class Surface:
    """f(V, alpha) of K channels: per speed node a polynomial in d_alpha = alpha - alpha*(V)
    through the climb trims, and a cubic spline in V of alpha*, the clamp range and the
    polynomial coefficients; plus E channels `extra` (n, E) that depend on V only, in the same
    spline (one gather per call)."""

    def __init__(self, table: ScheduleTable, values: np.ndarray, extra=None):
        n, m, K = values.shape
        j0 = table.level
        a0 = table.alpha[:, j0]
        d = table.alpha - a0[:, None]
        polys = np.stack([_poly_through(d[i], values[i]) for i in range(n)])  # (n, m, K)
        cols = [a0[:, None], d.min(1, keepdims=True), d.max(1, keepdims=True)]
        cols.append(polys.reshape(n, -1))
        extra = np.zeros((n, 0)) if extra is None else np.asarray(extra)
        self.spline = TorchSpline(table.speeds, np.concatenate(cols + [extra], 1))
        self.m, self.K, self.E = m, K, extra.shape[1]
        self._idx = {}

    def __call__(self, V: torch.Tensor, alpha: torch.Tensor, columns=None, extra=()):
        """(..., k) at airspeed V [m/s] and angle of attack alpha [rad] (...,); `columns`: a
        tuple of the k channels wanted (None: all K).  With `extra` (a tuple of e V-only
        channels) returns ((..., k), (..., e))."""
        cols = tuple(range(self.K)) if columns is None else tuple(columns)
        key = (cols, tuple(extra))
        if key not in self._idx:
            idx = (0, 1, 2) + tuple(3 + p * self.K + c for p in range(self.m) for c in cols)
            self._idx[key] = idx + tuple(3 + self.m * self.K + e for e in extra)
        k = len(cols)
        # one split, not many slices: each slice's backward would fill a zero tensor of the
        # whole output (the split's backward is one concatenation)
        sizes = [1, 1, 1] + [k] * self.m + [len(extra)]
        a0, lo, hi, *poly, rest = torch.split(self.spline(V, self._idx[key]), sizes, -1)
        d = torch.maximum(torch.minimum(alpha.unsqueeze(-1) - a0, hi), lo)
        y = poly[-1]
        for p in range(self.m - 2, -1, -1):
            y = y * d + poly[p]
        return (y, rest) if extra else y


ZERO_TOL = 1e-10  # -, a derivative below this at every trim is zero by symmetry (measured
# noise of the centred differences on those entries <= 7e-13; the smallest live one is 3e-5)


def _offsets(table: ScheduleTable) -> np.ndarray:
    """Per trim (n, m, 12): the flow-part offset a = Delta - cyc and the body-fixed offset
    b = cyc - D u*, with D = D_ctrl of the level trim at that speed and cyc = D[:, :2] u*[:2],
    the trim cyclic's loads (body-fixed, `NetworkLoads`).  With the level D the loads are
    NN + Delta at every trim of the table (at zero sideslip), climbs included."""
    D = table.control[:, table.level][:, None]  # (n, 1, 6, 4)
    u = table.controls
    cyc = np.einsum("...ij,...j->...i", D[..., :2], u[..., :2])
    b = cyc - np.einsum("...ij,...j->...i", D, u)
    return np.concatenate([table.delta - cyc, b], -1)


def _derivative_entries(table: ScheduleTable):
    """The live (input, row) entries of [D_rate | D_ctrl] at the level trims: (n, L) values,
    input index into (p, q, r)/Omega + (dA, dB, dC, dP), row index into the six coefficients."""
    j0 = table.level
    D = np.concatenate([table.rate[:, j0], table.control[:, j0]], -1)  # (n, 6, 7)
    live = np.argwhere(np.abs(D).max(0) > ZERO_TOL)  # (L, 2): (row, input)
    return D[:, live[:, 0], live[:, 1]], live[:, 1], live[:, 0]


def _direction(c, s):
    """(cos, sin) of beta_h, with (1, 0) where the horizontal flow is ~0 (`aero.flow` gives
    (0, 0) there): hover without a flow direction keeps the body-axis terms."""
    # `flow` regularises |v_h| by 1e-6 m/s, so below it (c, s) shrinks smoothly to (0, 0):
    # the whole sub-threshold region takes (1, 0) (a blend, not torch.where: fewer ops; adding
    # the mask to c alone would scale the terms by up to 1.7 there instead of rotating them)
    none = (c * c + s * s < 0.5).to(c.dtype)
    keep = 1.0 - none
    return c * keep + none, s * keep


def wind_frame_inputs(x: torch.Tensor, c, s) -> torch.Tensor:
    """(..., 7) inputs ((p, q, r)/Omega, dA, dB, dC, dP) in body axes -> in-plane wind frame:
    (p, q) and the cyclic (dA, dB) turned by -beta_h (`turn`), the rest unchanged."""
    p, q, r, dA, dB, dC, dP = x.unbind(-1)
    return torch.stack(
        [c * p + s * q, c * q - s * p, r, c * dA + s * dB, c * dB - s * dA, dC, dP], -1
    )


PAIRS = ((0, 1), (3, 4))  # the (x, y) pairs of the six coefficient rows that turn with beta_h


def rows_to_body(y: torch.Tensor, rows: tuple, c, s) -> torch.Tensor:
    """(..., r) wind-frame coefficient rows `rows` -> body axes (as `aero.to_body`); each of
    the pairs (0, 1) and (3, 4) must be in `rows` whole or not at all."""
    cols = list(y.unbind(-1))
    for i, j in PAIRS:
        if (i in rows) != (j in rows):
            raise ValueError(f"rows {rows}: rows {i} and {j} turn together")
        if i in rows:
            yi, yj = cols[rows.index(i)], cols[rows.index(j)]
            cols[rows.index(i)], cols[rows.index(j)] = yi * c - yj * s, yi * s + yj * c
    return torch.stack(cols, -1)


class OperatingSchedule:
    """The scheduled rotor terms at each sample's (V, alpha), in torch (see module doc).

    Offsets a, b: polynomials in d_alpha per speed node (Surface); the derivatives D_rate,
    D_ctrl: level trims, cubic spline in V (their change with the climb multiplies u - u*, a
    second-order term).  Entries zero by symmetry are not evaluated."""

    def __init__(self, table: ScheduleTable, sideslip: str = "wind_frame"):
        if sideslip not in SIDESLIP:
            raise ConfigError("schedule.sideslip", f"one of {SIDESLIP}, got {sideslip!r}")
        self.table, self.sideslip = table, sideslip
        off = _offsets(table)
        self.offset_rows = np.flatnonzero(np.abs(off).max((0, 1)) > 0)  # of the 12
        values, inputs, rows = _derivative_entries(table)
        self.offsets = Surface(table, off[..., self.offset_rows], values)
        self.d_inputs, self.d_rows = inputs, rows
        n, m = table.alpha.shape
        named = [getattr(table, k).reshape(n, m, -1) for k in ("controls", "delta")]
        self.named = Surface(table, np.concatenate(named, -1))
        j0 = table.level
        level = [table.alpha[:, j0 : j0 + 1], table.rate[:, j0].reshape(n, -1)]
        self.level = TorchSpline(
            table.speeds, np.concatenate(level + [table.control[:, j0].reshape(n, -1)], 1)
        )
        self._plans = {}

    def _plan(self, rows):
        """The per-interval matrices of `rows` (r of them), built once: C3 (n-1, 4, 3) maps the
        powers (t^3, t^2, t, 1) of the speed interval to (alpha*, d_min, d_max), and W
        (n-1, 4 m + 28, 2 r) maps the features of `_evaluate` to (a | b + D x) of the rows: the
        spline, the polynomial in d_alpha and the scatter onto the rows folded into one matrix."""
        if rows not in self._plans:
            r, m, K = len(rows), self.offsets.m, self.offsets.K
            coef = self.offsets.spline.coef  # (n-1, 4, 3 + m K + E), highest power first
            pos = {row: k for k, row in enumerate(rows)}
            W = torch.zeros(coef.shape[0], 4, m + 7, 2 * r, dtype=torch.float64)
            for c, o in enumerate(self.offset_rows):  # offsets: (t^q d^p) -> a or b of row o % 6
                if o % 6 in pos:
                    cols = [3 + p * K + c for p in range(m)]
                    W[:, :, :m, (o // 6) * r + pos[o % 6]] = coef[:, :, cols]
            for e, (row, j) in enumerate(zip(self.d_rows, self.d_inputs, strict=True)):
                if row in pos:  # derivative entries: (t^q x_j) -> the body-fixed part of row
                    W[:, :, m + j, r + pos[row]] += coef[:, :, 3 + m * K + e]
            W_off = W[:, :, :m].reshape(coef.shape[0], 4 * m, 2 * r)
            W_der = W[:, :, m:].reshape(coef.shape[0], 28, 2 * r)
            self._plans[rows] = (coef[..., :3].contiguous(), torch.cat([W_off, W_der], 1))
        return self._plans[rows]

    def terms(
        self,
        V: torch.Tensor,
        alpha: torch.Tensor,
        x: torch.Tensor,
        rows=(0, 1, 2, 3, 4, 5),
        sideslip=None,
    ):
        """At airspeed V [m/s], angle of attack alpha [rad] (...,) and inputs x (..., 7) =
        ((p, q, r)/Omega, dA, dB, dC, dP), for the coefficient rows `rows` (r of them):
        a (..., r), the flow-part offset, and the rest (..., r).  Rotor coefficients are then
        to_body(R + a) + rest.  `sideslip` = (cos beta_h, sin beta_h) (...,): with the spec's
        `wind_frame` the rest is to_body(b + D T(-beta) x), the linearisation taken in the
        in-plane wind frame (exact for any beta_h to first order: the rotor is axisymmetric,
        module doc); `body_fixed` or None: b + D x, the trim's cyclic and the deviations'
        loads fixed in body axes (right at beta_h = 0 only).

        The same function as `offsets` (spline in V, polynomial in d_alpha, derivative
        entries times x), evaluated per speed interval as one small matrix product: the
        samples of a batch mostly share one interval (a flight holds its speed), so there is
        no per-sample gather of the 74 spline channels (issue 11: that made the EKF 1.5x
        slower); a batch across intervals is grouped by interval."""
        turned = sideslip is not None and self.sideslip == "wind_frame"
        if turned:
            c, s = _direction(*sideslip)
            x = wind_frame_inputs(x, c, s)
        C3, W = self._plan(tuple(rows))
        shape, r = V.shape, len(rows)
        sp = self.offsets.spline
        v = V.reshape(-1).clamp(sp.lo, sp.hi)
        a_, x_ = alpha.reshape(-1), x.reshape(-1, 7)
        if v.numel() == 0:
            out = v.new_zeros(0, 2 * r)
        else:
            i = torch.bucketize(v.detach(), sp.inner, right=True)
            first, last = int(i.min()), int(i.max())
            if first == last:
                out = self._evaluate(first, v, a_, x_, C3, W)
            else:
                out = self._grouped(i, v, a_, x_, C3, W)
        a, b = torch.split(out.reshape(*shape, 2 * r), r, -1)
        return (a, rows_to_body(b, tuple(rows), c, s)) if turned else (a, b)

    def _evaluate(self, k, v, alpha, x, C3, W):
        """(N, 2 r) of `terms` for N samples all in speed interval k."""
        t = v - self.offsets.spline.knots[k]
        t2 = t * t
        T = torch.stack([t2 * t, t2, t, torch.ones_like(t)], -1)  # (N, 4)
        a0, lo, hi = (T @ C3[k]).unbind(-1)
        d = torch.maximum(torch.minimum(alpha - a0, hi), lo)
        powers = [torch.ones_like(d)]
        for _ in range(self.offsets.m - 1):
            powers.append(powers[-1] * d)
        Dp = torch.stack(powers, -1)  # (N, m): 1, d, d^2, ...
        n = len(t)
        feats = [(T[:, :, None] * Dp[:, None, :]).reshape(n, -1)]
        feats.append((T[:, :, None] * x[:, None, :]).reshape(n, -1))
        return torch.cat(feats, -1) @ W[k]

    def _grouped(self, i, v, alpha, x, C3, W):
        """`_evaluate` per speed interval present, back in the samples' order."""
        order = torch.argsort(i, stable=True)
        counts = torch.bincount(i, minlength=C3.shape[0]).tolist()
        chunks, start = [], 0
        for k, c in enumerate(counts):
            if c:
                idx = order[start : start + c]
                chunks.append(self._evaluate(k, v[idx], alpha[idx], x[idx], C3, W))
                start += c
        inverse = torch.empty_like(order)
        inverse[order] = torch.arange(len(order))
        return torch.cat(chunks)[inverse]

    def values(self, V, alpha=None, beta: float = 0.0) -> dict:
        """The scheduled quantities at (V, alpha) (numpy, for checks; alpha None: the level
        trim's): controls (..., 4) and delta (..., 6) at (V, alpha); rate (..., 6, 3) and
        control (..., 6, 4) of the level trim at V (what the loads use).  At a sideslip
        `beta` [rad] (a float) in body axes, as the loads see them (`terms`; delta: the
        rotor at the scheduled controls minus to_body(R)), to compare with a direct trim."""
        V = torch.as_tensor(np.asarray(V, dtype=float))
        with torch.no_grad():
            lev = self.level(V).numpy()
            a_level = lev[..., 0]
            alpha = a_level if alpha is None else np.asarray(alpha, dtype=float)
            y = self.named(V, torch.as_tensor(alpha)).numpy()
        lead = y.shape[:-1]
        out = {
            "alpha_level": a_level,
            "controls": y[..., :4],
            "delta": y[..., 4:],
            "rate": lev[..., 1:19].reshape(*lead, 6, 3),
            "control": lev[..., 19:].reshape(*lead, 6, 4),
        }
        return out if beta == 0.0 else self._turned(out, float(beta))

    def _turned(self, v: dict, beta: float) -> dict:
        """`values` at sideslip beta: wind_frame turns every quantity (R6, T3, T4 of `turn`);
        body_fixed keeps the controls and derivatives and turns Delta less the trim cyclic's
        loads."""
        R6, T3, T4 = turn(beta)
        if self.sideslip == "body_fixed":
            cyc = np.einsum("...ij,...j->...i", v["control"][..., :2], v["controls"][..., :2])
            return {**v, "delta": (v["delta"] - cyc) @ R6.T + cyc}
        return {
            **v,
            "controls": v["controls"] @ T4.T,
            "delta": v["delta"] @ R6.T,
            "rate": R6 @ v["rate"] @ T3.T,
            "control": R6 @ v["control"] @ T4.T,
        }


_SCHEDULES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def operating_schedule(P: VehicleParams, coefs, spec: ScheduleSpec | None = None):
    """The schedule of vehicle P for the coefficient set `coefs` (memoised per set and spec)."""
    spec = spec or default_spec()
    u = [float(c) for c in coefs.controls_ref.tolist()]
    if len(u) != 4 or not all(math.isfinite(c) for c in u):
        raise ConfigError("controls_ref", f"expected 4 finite controls, got {u}")
    per_set = _SCHEDULES.setdefault(coefs, {})
    key = (P.digest(), spec)
    if key not in per_set:
        per_set[key] = OperatingSchedule(build_table(P, spec, coefs), spec.sideslip)
    return per_set[key]
