"""Shared helpers of the estimator tests: short flights through the real configs."""

from __future__ import annotations

import yaml

from rotorwind.flight.run import Setup, fly
from rotorwind.paths import CONF_DIR


def conf_yaml(rel: str) -> dict:
    """One config file of conf/ as plain data."""
    return yaml.safe_load((CONF_DIR / rel).read_text())


def short_flight(
    duration: float,
    wind_block: dict,
    noise: bool = True,
    seed: int = 0,
    speed: float = 30.0,
    plan: list | None = None,
):
    """A closed-loop level flight at `speed` [m/s] (30: the paper's), 100 m in `wind_block` (a
    case's `wind`), logged with the paper's sensor noise or none; `plan`: a case's flight plan
    (then it sets the speed)."""
    sensors = conf_yaml("sensors/paper.yaml")
    if not noise:
        sensors = {k: (0.0 if k != "vt_uses_true_state" else v) for k, v in sensors.items()}
    case = {
        "name": "test",
        "duration_s": duration,
        "speed_mps": speed,
        "altitude_m": 100.0,
        "seed": seed,
        "window_s": [0.0, duration],
        "wind": wind_block,
    }
    if plan is not None:
        case["plan"] = plan
    cfg = {
        "vehicle": conf_yaml("vehicle/shrouded_fan.yaml"),
        "controller": conf_yaml("controller/lqr.yaml"),
        "sim": conf_yaml("sim/default.yaml"),
        "sensors": sensors,
        "case": case,
    }
    return fly(Setup.from_config(cfg), progress=False).log


CASE3_WIND = {  # the case-3 wind: (1, 1, -1) m/s with Dryden turbulence sigma 0.2 m/s, L 100 m
    "mean_mps": [1.0, 1.0, -1.0],
    "turbulence": {"sigma_mps": [0.2, 0.2, 0.2], "scale_m": [100.0, 100.0, 100.0]},
}


def turbulent_flight(duration: float, seed: int):
    """A noisy level 30 m/s flight in the case-3 wind (paper sensors)."""
    return short_flight(duration, CASE3_WIND, noise=True, seed=seed)
