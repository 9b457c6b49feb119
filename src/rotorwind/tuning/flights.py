"""The tuning set (conf/tuning_flights/): loading, the disjointness check against the reported
cases, and the simulated logs cached on disk (they do not depend on the estimators' constants,
so a trial only estimates)."""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path

from omegaconf import OmegaConf

from ..config import check_number, to_plain
from ..errors import ConfigError
from ..flight.cases import Case
from ..flight.log import FlightLog
from ..flight.run import Setup, fly
from ..paths import CONF_DIR

FLIGHT_DIR = CONF_DIR / "tuning_flights"
CASE_DIR = CONF_DIR / "case"
PACKAGE_DIR = Path(__file__).resolve().parents[1]
_SIM_SOURCES = ("flight", "vehicle")  # code a cached log depends on (its digest is in the key)
_NOT_SIM = ("figures.py", "logio.py")  # in those folders, but no part of a simulated flight
_MEMO: dict[Path, FlightLog] = {}  # logs already read in this process (Hydra's basic launcher
# runs every trial in one process)


def _load(directory: Path, name: str, what: str) -> dict:
    path = directory / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in directory.glob("*.yaml"))
        raise ConfigError(what, f"unknown flight {name!r}; available: {known}")
    return to_plain(OmegaConf.load(path))


def tuning_flight(name: str, duration_s: float | None = None) -> dict:
    """The plain case dict of one tuning flight (window end filled in) [s, m/s, m].

    duration_s: a shorter flight (tests, quick looks); the window is clipped to it (its start to
    at most half of it), a step after the new end is simply not flown."""
    case = _load(FLIGHT_DIR, name, "flights")
    Case.from_config(case, prefix=f"{name}.")  # validate before anything runs
    if case["window_s"][1] is None:
        case["window_s"] = [case["window_s"][0], case["duration_s"]]
    if duration_s is None:
        return case
    d = check_number("duration_s", duration_s, lo=0.0, strict_lo=True)
    w0, w1 = case["window_s"]
    case["duration_s"], case["window_s"] = d, [min(w0, d / 2), min(w1, d)]
    return case


def tuning_set() -> list[str]:
    """Names of every flight of the tuning set."""
    return sorted(p.stem for p in FLIGHT_DIR.glob("*.yaml"))


def reported_cases() -> dict[str, dict]:
    """Every reported case of conf/case/ (the test set: the paper's five and the manoeuvres),
    by name, as written (not validated here: a manoeuvre case has its own schema)."""
    return {p.stem: _load(CASE_DIR, p.stem, "cases") for p in sorted(CASE_DIR.glob("*.yaml"))}


def _signature(case: dict) -> str:
    """(wind, seed, speed, plan): what makes two flights the same flight."""
    speed = case.get("speed_mps")
    keys = [case.get("wind") or {}, case.get("seed"), speed, case.get("plan")]
    return json.dumps(keys, sort_keys=True, default=str)


def check_disjoint(flights: list[dict], cases: dict[str, dict]) -> None:
    """Refuse a tuning flight that is a reported case by name or by (wind, seed, speed)."""
    signatures = {_signature(c): name for name, c in cases.items()}
    for flight in flights:
        if flight["name"] in cases:
            raise ConfigError("flights", f"{flight['name']!r} is a reported case, not tuning data")
        twin = signatures.get(_signature(flight))
        if twin is not None:
            raise ConfigError("flights", f"{flight['name']!r} flies the same flight as {twin}")


@functools.cache  # once per process: a study's trials all read the same logs
def _source_digest() -> str:
    h = hashlib.sha256()
    for sub in _SIM_SOURCES:
        for path in sorted((PACKAGE_DIR / sub).rglob("*.py")):
            if path.name not in _NOT_SIM:
                h.update(path.read_bytes())
    return h.hexdigest()


def cache_key(setup_cfg: dict) -> str:
    """Digest of everything a simulated log depends on: configs and simulator source."""
    text = json.dumps(setup_cfg, sort_keys=True, default=str) + _source_digest()
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def flight_log(setup_cfg: dict, cache_dir: Path | None) -> FlightLog:
    """Simulate the flight of setup_cfg (vehicle, controller, sim, sensors, case) or read it from
    the cache (a folder, relative to the working directory), where it is stored under a
    digest of its inputs."""
    if cache_dir is None:
        return fly(Setup.from_config(setup_cfg), progress=False).log
    path = Path(cache_dir) / f"{setup_cfg['case']['name']}-{cache_key(setup_cfg)}.npz"
    if path in _MEMO:
        return _MEMO[path]
    if path.is_file():
        log = FlightLog.load(path)
    else:
        log = fly(Setup.from_config(setup_cfg), progress=False).log
        log.save(path)
    _MEMO[path] = log
    return log
