"""Flight plans: a case's `plan:` points, their trims, the ramped reference and its tracking.

A plan is a list of points {t_s, speed_mps, heading_deg, climb_mps}: ground speed [m/s] along the
heading, heading psi [deg] (the track turns with it), climb rate [m/s] (altitude is not held).
Between two points every quantity ramps linearly in time; after the last point it holds. Each
segment is trimmed at nodes along it (`vehicle.trim.trim_flight`) with the segment's ramp rates as
feed-forward (along-path acceleration, yaw rate of a coordinated turn, climb-rate change), and the
reference (x_ref, u_ref) of the LQR is interpolated linearly in time between nodes. A plan the
vehicle cannot fly raises ConfigError naming the point (`case.plan[i]`) before anything flies.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np

from .. import config
from ..constants import DEG
from ..errors import ConfigError, TrimError
from ..vehicle.dynamics import VehicleModel
from ..vehicle.trim import FlightCondition, Trim, trim_flight

POINT_KEYS = ("t_s", "speed_mps", "heading_deg", "climb_mps")
LIMIT_KEYS = (
    "max_bank_deg",
    "max_pitch_deg",
    "max_accel_mps2",
    "max_yaw_rate_dps",
    "max_climb_mps",
    "node_speed_mps",
    "node_heading_deg",
    "node_climb_mps",
    "settle_s",
    "goal_speed_mps",
    "goal_heading_deg",
    "blend_s",
)
N_REG = 9  # regulated states u..r (flight.lqr)


@dataclass(frozen=True)
class PlanPoint:
    t: float  # s
    speed: float  # m/s, ground speed
    heading: float  # rad
    climb: float  # m/s


@dataclass(frozen=True)
class PlanLimits:
    """What a plan may ask of the vehicle (conf/sim/default.yaml `plan`), angles in rad."""

    max_bank: float
    max_pitch: float
    max_accel: float  # m/s^2
    max_yaw_rate: float  # rad/s
    max_climb: float  # m/s
    node_speed: float  # m/s between trim nodes
    node_heading: float  # rad between trim nodes
    node_climb: float  # m/s between trim nodes
    settle_s: float  # s after a ramp before its tracking error is scored
    goal_speed: float  # m/s, tracking goal after each ramp (issue 11)
    goal_heading: float  # deg, tracking goal after each ramp (issue 11)
    blend_s: float = 0.0  # s over which the reference moves from one segment's trim to the next

    @classmethod
    def from_config(cls, cfg, prefix: str = "sim.plan.") -> PlanLimits:
        """From the sim config's `plan` block; every key required (units in the YAML)."""
        cfg = _block(config.to_plain(cfg), prefix.rstrip("."), LIMIT_KEYS)
        pos = {
            k: config.positive(cfg, k, prefix)
            for k in LIMIT_KEYS
            if k not in ("settle_s", "blend_s")
        }
        return cls(
            max_bank=pos["max_bank_deg"] * DEG,
            max_pitch=pos["max_pitch_deg"] * DEG,
            max_accel=pos["max_accel_mps2"],
            max_yaw_rate=pos["max_yaw_rate_dps"] * DEG,
            max_climb=pos["max_climb_mps"],
            node_speed=pos["node_speed_mps"],
            node_heading=pos["node_heading_deg"] * DEG,
            node_climb=pos["node_climb_mps"],
            settle_s=config.number(cfg, "settle_s", prefix, lo=0.0),
            goal_speed=pos["goal_speed_mps"],
            goal_heading=pos["goal_heading_deg"],
            blend_s=config.number(cfg, "blend_s", prefix, lo=0.0),
        )


def _block(cfg, name: str, valid: tuple) -> dict:
    if not isinstance(cfg, dict):
        raise ConfigError(name, f"expected a mapping, got {cfg!r}")
    for key in cfg:
        if key not in valid:
            raise ConfigError(f"{name}.{key}", f"unknown key; valid keys are {', '.join(valid)}")
    return cfg


def parse_plan(raw, prefix: str = "case.plan") -> tuple[PlanPoint, ...]:
    """Plan points from a case's `plan` list: keys checked, t_s from 0 and strictly increasing."""
    if not isinstance(raw, list | tuple) or len(raw) < 1:
        raise ConfigError(prefix, f"expected a non-empty list of points, got {raw!r}")
    points = []
    for i, item in enumerate(raw):
        name = f"{prefix}[{i}]"
        item = _block(item, name, POINT_KEYS)
        sub = name + "."
        point = PlanPoint(
            t=config.number(item, "t_s", sub, lo=0.0),
            speed=config.number(item, "speed_mps", sub, lo=0.0, strict_lo=True),
            heading=config.number(item, "heading_deg", sub) * DEG,
            climb=config.number(item, "climb_mps", sub),
        )
        if i == 0 and point.t != 0.0:
            raise ConfigError(sub + "t_s", f"the first point must be at t = 0, got {point.t}")
        if i > 0 and not point.t > points[-1].t:
            raise ConfigError(
                sub + "t_s", f"times must increase: {point.t} s after {points[-1].t} s"
            )
        points.append(point)
    return tuple(points)


def _segment_rates(a: PlanPoint, b: PlanPoint) -> tuple[float, float, float]:
    """(speed ramp [m/s^2], yaw rate [rad/s], climb-rate ramp [m/s^2]) from a to b."""
    dt = b.t - a.t
    return (b.speed - a.speed) / dt, (b.heading - a.heading) / dt, (b.climb - a.climb) / dt


def check_rates(points, limits: PlanLimits, speed_max: float, prefix: str = "case.plan"):
    """Refuse a point or ramp beyond the limits, naming the point."""
    for i, p in enumerate(points):
        name = f"{prefix}[{i}]"
        if p.speed > speed_max:
            raise ConfigError(
                f"{name}.speed_mps", f"{p.speed} m/s beyond the {speed_max} m/s limit"
            )
        if abs(p.climb) > limits.max_climb:
            raise ConfigError(
                f"{name}.climb_mps", f"|{p.climb}| m/s beyond the {limits.max_climb} m/s limit"
            )
        if not abs(p.climb) < p.speed:
            raise ConfigError(f"{name}.climb_mps", f"|climb| must be below the speed {p.speed}")
        if i == 0:
            continue
        acc, yaw, _ = _segment_rates(points[i - 1], p)
        if abs(acc) > limits.max_accel:
            raise ConfigError(
                f"{name}.speed_mps",
                f"ramp of {acc:.3g} m/s^2 from point {i - 1} beyond {limits.max_accel} m/s^2",
            )
        if abs(yaw) > limits.max_yaw_rate:
            raise ConfigError(
                f"{name}.heading_deg",
                f"turn of {math.degrees(yaw):.3g} deg/s from point {i - 1} beyond "
                f"{math.degrees(limits.max_yaw_rate):.3g} deg/s",
            )


@dataclass(frozen=True)
class Segment:
    """Trim nodes over [t0, t1): times (m+1,), x_ref (m+1, 9), u_ref (m+1, 4)."""

    times: tuple
    x_ref: np.ndarray
    u_ref: np.ndarray


class PlanReference:
    """Time-varying LQR reference (x_ref 9, u_ref 4) and the plan's (speed, heading, climb)."""

    def __init__(self, points, segments, trims, altitude0: float, blend_s: float = 0.0):
        self.points, self.segments, self.trims = points, segments, trims
        self.altitude0, self.blend_s = altitude0, blend_s
        self._starts = [p.t for p in points]

    def _find(self, t: float) -> int:
        """Index of the segment holding t; len(points) - 1 after the last point (the hold)."""
        return max(bisect.bisect_right(self._starts, t) - 1, 0)

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(x_ref (9,), u_ref (4,)) at t [s], linear between trim nodes.

        At a point where the ramp rates change, the trims jump (a turn's bank, an acceleration's
        pitch): within blend_s centred on the point the reference moves linearly from the
        previous segment's trim to the next one's, so the LQR sees a ramp, not a step (a step of
        6-12 deg in theta_ref kicks the collective by +-30 deg). Centred, so that a turn's bank
        is held as long in total as the plan's yaw rate asks (a blend after the point would add
        blend_s / 2 of turn). The heading is not blended: it follows the plan's ramp.
        """
        i = self._find(t)
        x, u = self._segment_at(self.segments[i], t)
        half = 0.5 * self.blend_s
        k = i + 1 if i + 1 < len(self.points) and self.points[i + 1].t - t < half else i
        lag = t - self.points[k].t
        if k == 0 or not -half <= lag < half:
            return x, u
        xa, ua = self._segment_at(self.segments[k - 1], t)
        xb, ub = self._segment_at(self.segments[k], t)
        f = 0.5 + lag / self.blend_s
        psi = x[5]
        x = xa + f * (xb - xa)
        x[5] = psi
        return x, ua + f * (ub - ua)

    @staticmethod
    def _segment_at(seg: Segment, t: float) -> tuple[np.ndarray, np.ndarray]:
        times = seg.times
        if len(times) == 1:
            return seg.x_ref[0], seg.u_ref[0]
        k = min(max(bisect.bisect_right(times, t) - 1, 0), len(times) - 2)
        f = (t - times[k]) / (times[k + 1] - times[k])
        f = min(max(f, 0.0), 1.0)
        return (
            seg.x_ref[k] + f * (seg.x_ref[k + 1] - seg.x_ref[k]),
            seg.u_ref[k] + f * (seg.u_ref[k + 1] - seg.u_ref[k]),
        )

    def command(self, t) -> np.ndarray:
        """(len(t), 3): the plan's speed [m/s], heading [rad], climb [m/s] at times t [s]."""
        return plan_command(self.points, t)

    def altitude(self, t: float) -> float:
        """Reference altitude [m]: the start altitude plus the integrated plan climb rate."""
        alt, p = self.altitude0, self.points
        for a, b in zip(p, p[1:] + (None,), strict=True):
            t1 = t if b is None else min(t, b.t)
            if t1 <= a.t:
                break
            c1 = a.climb if b is None else a.climb + (b.climb - a.climb) * (t1 - a.t) / (b.t - a.t)
            alt += 0.5 * (a.climb + c1) * (t1 - a.t)
        return alt

    def distance(self, t: float) -> float:
        """Flown (ground) distance [m] at t along the plan's reference speed."""
        ts = np.array([q.t for q in self.points] + [max(t, self.points[-1].t)])
        vs = np.array([q.speed for q in self.points] + [self.points[-1].speed])
        grid = np.union1d(ts[ts <= t], [t])
        v = np.interp(grid, ts, vs)
        return float(np.sum(0.5 * (v[1:] + v[:-1]) * np.diff(grid)))

    def as_meta(self) -> list:
        """The plan as plain dicts (log meta, summary)."""
        return [
            {
                "t_s": p.t,
                "speed_mps": p.speed,
                "heading_deg": math.degrees(p.heading),
                "climb_mps": p.climb,
            }
            for p in self.points
        ]


def plan_command(points, t) -> np.ndarray:
    """(len(t), 3): speed [m/s], heading [rad], climb [m/s] of plan points at times t [s]
    (linear ramps between points, held after the last)."""
    t = np.asarray(t, dtype=float)
    ts = [q.t for q in points]
    return np.stack(
        [np.interp(t, ts, [getattr(q, k) for q in points]) for k in ("speed", "heading", "climb")],
        axis=1,
    )


def _n_nodes(a: PlanPoint, b: PlanPoint, limits: PlanLimits) -> int:
    steps = (
        abs(b.speed - a.speed) / limits.node_speed,
        abs(b.heading - a.heading) / limits.node_heading,
        abs(b.climb - a.climb) / limits.node_climb,
    )
    return max(1, math.ceil(max(steps)))


def _trim_node(model, fc, altitude, wind, limits, name, cache) -> Trim:
    key = (fc, round(altitude, 6), wind)
    if key in cache:
        return cache[key]
    try:
        trim = trim_flight(model, fc, altitude, wind)
    except TrimError as err:
        raise ConfigError(name, f"no trim: {err}") from None
    phi, theta = trim.state[3], trim.state[4]
    if abs(phi) > limits.max_bank:
        raise ConfigError(
            name,
            f"bank {math.degrees(phi):.1f} deg beyond the {math.degrees(limits.max_bank):.0f} deg "
            f"limit (at {fc.speed:.3g} m/s, yaw rate {math.degrees(fc.yaw_rate):.3g} deg/s)",
        )
    if abs(theta) > limits.max_pitch:
        raise ConfigError(
            name,
            f"pitch {math.degrees(theta):.1f} deg beyond the "
            f"{math.degrees(limits.max_pitch):.0f} deg limit (at {fc.speed:.3g} m/s)",
        )
    cache[key] = trim
    return trim


def build_reference(
    model: VehicleModel,
    points,
    limits: PlanLimits,
    altitude0: float,
    wind_at,
    speed_max: float,
    prefix: str = "case.plan",
) -> PlanReference:
    """Validate and trim the plan: `wind_at(altitude)` is the NED wind the trims are flown in
    (the steady wind at t = 0, sheared to the reference altitude). ConfigError naming the point
    for anything the vehicle cannot fly."""
    check_rates(points, limits, speed_max, prefix)
    ref = PlanReference(points, [], [], altitude0, limits.blend_s)
    cache: dict = {}
    segments = []
    for i, a in enumerate(points):
        b = points[i + 1] if i + 1 < len(points) else None
        name = f"{prefix}[{i if b is None else i + 1}]"
        if b is None:
            times = (a.t,)
            conds = [FlightCondition(a.speed, a.heading, a.climb)]
        else:
            acc, yaw, climb_acc = _segment_rates(a, b)
            m = _n_nodes(a, b, limits)
            times = tuple(a.t + (b.t - a.t) * k / m for k in range(m + 1))
            conds = []
            for t in times:
                f = (t - a.t) / (b.t - a.t)
                conds.append(
                    FlightCondition(
                        a.speed + f * (b.speed - a.speed),
                        a.heading + f * (b.heading - a.heading),
                        a.climb + f * (b.climb - a.climb),
                        yaw,
                        acc,
                        climb_acc,
                    )
                )
        trims = []
        for t, fc in zip(times, conds, strict=True):
            alt = ref.altitude(t)
            trims.append(_trim_node(model, fc, alt, tuple(wind_at(alt)), limits, name, cache))
        segments.append(
            Segment(
                times,
                np.array([tr.state[:N_REG] for tr in trims]),
                np.array([tr.controls for tr in trims]),
            )
        )
        ref.trims.append(trims)
    ref.segments = segments
    return ref


def wrap(angle):
    """Angle(s) wrapped to (-pi, pi] [rad]."""
    return np.pi - np.mod(np.pi - np.asarray(angle), 2 * np.pi)


def flown(state: np.ndarray, state_dot: np.ndarray) -> np.ndarray:
    """(N, 3): flown ground speed [m/s], heading psi [rad], climb rate -z_dot [m/s]."""
    return np.stack([np.linalg.norm(state[:, :3], axis=1), state[:, 5], -state_dot[:, 11]], axis=1)


def tracking(ref: PlanReference, t, state, state_dot, settle_s: float, t_end=None) -> list:
    """Per ramp (a segment whose command changes): the largest |error| of speed [m/s], heading
    [deg] and climb [m/s] over [end + settle_s, next ramp start or end of flight], and the errors
    at the ramp's end. The goal of MODELING s.6 / issue 11: speed <= 1 m/s, heading <= 3 deg."""
    t = np.asarray(t)
    cmd, got = ref.command(t), flown(state, state_dot)
    err = got - cmd
    err[:, 1] = np.degrees(wrap(err[:, 1]))
    p = ref.points
    t_end = float(t[-1]) if t_end is None else t_end
    ramps = [
        i
        for i in range(len(p) - 1)
        if (p[i].speed, p[i].heading, p[i].climb)
        != (p[i + 1].speed, p[i + 1].heading, p[i + 1].climb)
    ]
    out = []
    for j, i in enumerate(ramps):
        end = p[i + 1].t
        if end > t_end:
            break
        stop = p[ramps[j + 1]].t if j + 1 < len(ramps) else t_end
        win = (t >= min(end + settle_s, stop)) & (t <= stop)
        k_end = int(np.argmin(np.abs(t - end)))
        out.append(
            {
                "from_point": i,
                "to_point": i + 1,
                "window_s": [float(min(end + settle_s, stop)), float(stop)],
                "max_abs_error": {
                    n: float(np.max(np.abs(err[win, c]))) for c, n in enumerate(_ERR_NAMES)
                },
                "error_at_end": {n: float(err[k_end, c]) for c, n in enumerate(_ERR_NAMES)},
            }
        )
    return out


_ERR_NAMES = ("speed_mps", "heading_deg", "climb_mps")


def plan_summary(ref: PlanReference, t, state, state_dot, limits: PlanLimits) -> dict:
    """The flown plan for summary.json: points, command against flown at each point's time,
    per-ramp tracking errors and whether each meets the goal."""
    t = np.asarray(t)
    cmd, got = ref.command(t), flown(state, state_dot)
    at_points = []
    for p in ref.points:
        if p.t > t[-1]:
            break
        k = int(np.argmin(np.abs(t - p.t)))
        at_points.append(
            {
                "t_s": float(t[k]),
                "command": _named(cmd[k]),
                "flown": _named(got[k]),
            }
        )
    ramps = tracking(ref, t, state, state_dot, limits.settle_s)
    for r in ramps:
        e = r["max_abs_error"]
        r["goal_met"] = bool(
            e["speed_mps"] <= limits.goal_speed and e["heading_deg"] <= limits.goal_heading
        )
    return {
        "points": ref.as_meta(),
        "at_points": at_points,
        "ramps": ramps,
        "goal": {"speed_mps": limits.goal_speed, "heading_deg": limits.goal_heading},
        "settle_s": limits.settle_s,
    }


def _named(row) -> dict:
    return {
        "speed_mps": float(row[0]),
        "heading_deg": math.degrees(row[1]),
        "climb_mps": float(row[2]),
    }
