"""Flight cases as plain dataclasses built from `conf/case/*.yaml`.

Unknown keys are refused (a typo would otherwise fly as if the key were absent). A case whose
windows reach past its duration (`case.duration_s` shortened on the command line, or
`duration_s` of the evaluation) is fitted by `fit_to_duration`, with a logged notice.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field

from .. import config
from ..errors import ConfigError

_log = logging.getLogger(__name__)

CASE_KEYS = (
    "name",
    "description",
    "duration_s",
    "speed_mps",
    "altitude_m",
    "seed",
    "window_s",
    "step_time_s",
    "settle_band_mps",
    "wind",
    "plan",
)


def check_keys(cfg, prefix: str = "case.") -> None:
    """ConfigError naming the first key of a case mapping that is not in CASE_KEYS."""
    if not isinstance(cfg, dict):
        raise ConfigError(prefix.rstrip("."), f"expected a mapping, got {cfg!r}")
    for key in cfg:
        if key not in CASE_KEYS:
            raise ConfigError(
                prefix + str(key), f"unknown key; valid keys are {', '.join(CASE_KEYS)}"
            )


def fit_to_duration(cfg: dict, duration=None, prefix: str = "case.") -> dict:
    """A copy of a plain case mapping with `duration_s` set to `duration` (if given), a null
    window end resolved to the duration, and everything that no longer fits moved inside it:

    - window_s [w0, w1] -> [min(w0, T/2), min(w1, T)] (a window past the end keeps the second
      half of the flight);
    - step_time_s -> min(step, T/4), and the step gust's t0_s with it (the step response needs
      time to settle; evaluation's historical rule);
    - plan points after T are never reached (left as they are; the notice says so).

    Each change is logged as one notice naming the case. Unchanged cases are returned as is.
    """
    case = copy.deepcopy(cfg)
    if duration is not None:
        case["duration_s"] = float(
            config.check_number(prefix + "duration_s", duration, lo=0.0, strict_lo=True)
        )
    total = config.positive(case, "duration_s", prefix)
    window = config.get(case, "window_s", prefix)
    if isinstance(window, list | tuple) and len(window) == 2 and window[1] is None:
        case["window_s"] = window = [window[0], total]
    notes = []
    if (
        isinstance(window, list | tuple)
        and len(window) == 2
        and all(isinstance(v, int | float) for v in window)
    ):
        fitted = [min(window[0], total / 2), min(window[1], total)]
        if fitted != list(window):
            notes.append(f"window_s {list(window)} -> {fitted}")
            case["window_s"] = fitted
    step = case.get("step_time_s")
    if isinstance(step, int | float) and step > total / 4 and duration is not None:
        case["step_time_s"] = total / 4
        notes.append(f"step_time_s {step} -> {total / 4}")
        gust = (case.get("wind") or {}).get("step")
        if isinstance(gust, dict) and "t0_s" in gust:
            gust["t0_s"] = total / 4
            notes.append(f"wind.step.t0_s -> {total / 4}")
    plan = case.get("plan")
    if isinstance(plan, list) and any(
        isinstance(p, dict) and isinstance(p.get("t_s"), int | float) and p["t_s"] > total
        for p in plan
    ):
        notes.append(f"plan points after {total} s are not flown")
    if notes:
        _log.warning("case %s shortened to %g s: %s", case.get("name"), total, "; ".join(notes))
    return case


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    duration: float  # s
    speed: float  # m/s, initial flight speed (along north without a plan)
    altitude: float  # m
    seed: int
    window: tuple[float, float]  # s, metric window
    wind: dict = field(default_factory=dict)  # raw wind block, built by flight.wind.build_wind
    step_time: float | None = None  # s, for step-response metrics (case 1)
    plan: list | None = None  # raw plan points, parsed by flight.plan.parse_plan

    @classmethod
    def from_config(cls, cfg, prefix: str = "case.") -> Case:
        """From a case mapping; unknown keys refused, windows fitted to the duration."""
        cfg = config.to_plain(cfg)
        check_keys(cfg, prefix)
        cfg = fit_to_duration(cfg, None, prefix)
        duration = config.positive(cfg, "duration_s", prefix)
        window = config.vector(cfg, "window_s", 2, prefix, lo=0.0, hi=duration)
        if window[1] <= window[0]:
            raise ConfigError(prefix + "window_s", f"end must exceed start, got {list(window)}")
        step = cfg.get("step_time_s")
        plan = cfg.get("plan")
        return cls(
            name=str(config.get(cfg, "name", prefix)),
            description=str(cfg.get("description", "")),
            duration=duration,
            speed=_initial_speed(cfg, plan, prefix),
            altitude=config.number(cfg, "altitude_m", prefix, lo=0.0, hi=2000.0),
            seed=int(config.number(cfg, "seed", prefix, lo=0)),
            window=window,
            wind=dict(cfg.get("wind") or {}),
            step_time=None if step is None else config.number(cfg, "step_time_s", prefix, lo=0.0),
            plan=None if plan is None else list(plan),
        )


def _initial_speed(cfg: dict, plan, prefix: str) -> float:
    """speed_mps, or the first plan point's speed when a plan is given (they must agree)."""
    if plan is None or "speed_mps" in cfg:
        speed = config.number(cfg, "speed_mps", prefix, lo=0.0, hi=45.0)
    if plan is None:
        return speed
    if not isinstance(plan, list) or not plan or not isinstance(plan[0], dict):
        raise ConfigError(prefix + "plan", f"expected a non-empty list of points, got {plan!r}")
    first = config.number(plan[0], "speed_mps", prefix + "plan[0].", lo=0.0, strict_lo=True)
    if "speed_mps" in cfg and speed != first:
        raise ConfigError(
            prefix + "speed_mps", f"{speed} m/s differs from the plan's first point ({first} m/s)"
        )
    return first
