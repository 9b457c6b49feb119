"""The paper's flight cases as plain dataclasses built from `conf/case/*.yaml`."""

from __future__ import annotations

from dataclasses import dataclass, field

from .. import config as C
from ..errors import ConfigError


@dataclass(frozen=True)
class Case:
    name: str
    description: str
    duration: float  # s
    speed: float  # m/s, initial level flight north
    altitude: float  # m
    seed: int
    window: tuple[float, float]  # s, metric window
    wind: dict = field(default_factory=dict)  # raw wind block, built by flight.wind.build_wind
    step_time: float | None = None  # s, for step-response metrics (case 1)

    @classmethod
    def from_config(cls, cfg, prefix: str = "case.") -> Case:
        cfg = C.to_plain(cfg)
        duration = C.positive(cfg, "duration_s", prefix)
        raw = C.get(cfg, "window_s", prefix)
        if isinstance(raw, list | tuple) and len(raw) == 2 and raw[1] is None:
            raw = [raw[0], duration]  # null end: to the end of the flight
        window = C.vector({"window_s": raw}, "window_s", 2, prefix, lo=0.0, hi=duration)
        if window[1] <= window[0]:
            raise ConfigError(prefix + "window_s", f"end must exceed start, got {list(window)}")
        step = cfg.get("step_time_s")
        return cls(
            name=str(C.get(cfg, "name", prefix)),
            description=str(cfg.get("description", "")),
            duration=duration,
            speed=C.number(cfg, "speed_mps", prefix, lo=0.0, hi=45.0),
            altitude=C.number(cfg, "altitude_m", prefix, lo=0.0, hi=2000.0),
            seed=int(C.number(cfg, "seed", prefix, lo=0)),
            window=window,
            wind=dict(cfg.get("wind") or {}),
            step_time=None if step is None else C.number(cfg, "step_time_s", prefix, lo=0.0),
        )

    def with_duration(self, duration: float) -> Case:
        """A shortened copy (tests, quick runs); the window is clipped to the new duration."""
        w0, w1 = self.window
        w0 = min(w0, duration / 2)
        return Case(
            self.name,
            self.description,
            duration,
            self.speed,
            self.altitude,
            self.seed,
            (w0, min(w1, duration)),
            self.wind,
            self.step_time,
        )
