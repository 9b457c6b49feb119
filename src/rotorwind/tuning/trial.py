"""One trial of a tuning study: the estimator of the trial's config on every tuning flight."""

from __future__ import annotations

import copy
import time
from pathlib import Path

from ..atomic import write_json
from ..config import get, number, to_plain
from ..errors import ConfigError, RotorwindError
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams
from .flights import cache_key, check_disjoint, flight_log, reported_cases, tuning_flight
from .objective import flight_score, objective, settings

# A trial whose estimator fails (no stabilising Riccati solution, a non-finite estimate) scores
# this [m/s]: far above any estimate's error, and finite so that the sampler can use it.
FAILED_SCORE = 1.0e3
# Entries of the EKF's state_process_sigma a study may set as one number each (12 states:
# u v w, phi theta psi, p q r, x y z).  The angle and position kinematics are exact, so their
# entries only keep the Riccati problem stabilisable and are not tuned.
PROCESS_GROUPS = {"velocity_process_sigma": slice(0, 3), "rate_process_sigma": slice(6, 9)}
_COEFS: dict = {}  # coefficient sets already loaded in this process


def variant_of(cfg: dict) -> dict:
    """The sensor variant the study tunes for: {sensors, estimator_overrides}."""
    name = str(get(cfg, "variant"))
    variants = get(cfg, "variants")
    if name not in variants:
        raise ConfigError("variant", f"unknown {name!r}; one of {sorted(variants)}")
    return variants[name] or {}


def estimator_config(cfg: dict) -> dict:
    """The trial's estimator config: the group, the variant's overrides, the process groups."""
    est = copy.deepcopy(get(cfg, "estimator"))
    name = str(get(est, "name", "estimator."))
    est.update((variant_of(cfg).get("estimator_overrides") or {}).get(name) or {})
    for key, entries in PROCESS_GROUPS.items():
        value = cfg.get(key)
        if value is None:
            continue
        if "state_process_sigma" not in est:
            raise ConfigError(key, f"estimator {name!r} has no state_process_sigma")
        sigma = list(est["state_process_sigma"])
        sigma[entries] = [number(cfg, key, lo=0.0, strict_lo=True)] * 3
        est["state_process_sigma"] = sigma
    return est


def _flight_config(est: dict, flight: dict, from_case: bool) -> dict:
    """The paper sets V of Eq. (33) from the flight's turbulence sigma (as the evaluation)."""
    if not from_case or "turbulence_sigma_mps" not in est:
        return est
    turb = (flight.get("wind") or {}).get("turbulence") or {}
    return {**est, "turbulence_sigma_mps": list(turb.get("sigma_mps", [0.0, 0.0, 0.0]))}


def _coefficients(cfg: dict, params: VehicleParams):
    key = (cfg.get("coefficients", "networks"), cfg.get("checkpoints"), params.digest())
    if key not in _COEFS:
        _COEFS[key] = coefficient_set(key[0], params, key[1])
    return _COEFS[key]


def _score_flight(cfg, est_cfg, flight, params, coefs, obj) -> dict:
    variant = variant_of(cfg)
    sensors_cfg = {**cfg["sensors"], **(variant.get("sensors") or {})}
    setup_cfg = {k: cfg[k] for k in ("vehicle", "controller", "sim")}
    setup_cfg = {**setup_cfg, "sensors": sensors_cfg, "case": flight}
    log = flight_log(setup_cfg, cfg.get("cache_dir"))
    ec = _flight_config(est_cfg, flight, bool(cfg.get("ekf_turbulence_from_case", True)))
    try:
        estimator = build_estimator(ec, params, SensorNoise.from_config(cfg["sensors"]), coefs)
        (result,) = estimate(estimator, log)
    except RotorwindError as exc:
        return {"score": FAILED_SCORE, "error": str(exc)}
    score = flight_score(log.t, result.wind, log.wind_true, flight, obj)
    if score["score"] > FAILED_SCORE:  # a non-finite or diverged estimate
        score = {**score, "score": FAILED_SCORE, "error": "estimate diverged"}
    return {**score, "log_key": cache_key(setup_cfg)}  # which simulated log was scored


def run_trial(cfg, out_dir: Path | None = None, params: dict | None = None) -> dict:
    """Estimate every tuning flight with the trial's constants; the record, written to
    out_dir/trial.json when given.  params: the values the sampler chose (recorded)."""
    cfg = to_plain(cfg)
    obj = settings(get(cfg, "objective"))
    names = list(get(cfg, "flights") or [])
    if not names:
        raise ConfigError("flights", "give at least one tuning flight")
    flights = [tuning_flight(n, cfg.get("duration_s")) for n in names]
    check_disjoint(flights, reported_cases())
    est_cfg = estimator_config(cfg)
    vehicle = VehicleParams.from_config(cfg["vehicle"])
    coefs = _coefficients(cfg, vehicle)
    start = time.perf_counter()
    scores = {f["name"]: _score_flight(cfg, est_cfg, f, vehicle, coefs, obj) for f in flights}
    record = {
        "study": cfg.get("study"),
        "variant": cfg["variant"],
        "params": params or {},
        "objective_mps": objective(scores),
        "flights": scores,
        "estimator": est_cfg,
        "wall_time_s": time.perf_counter() - start,
    }
    if out_dir is not None:
        write_json(Path(out_dir) / "trial.json", record)
    return record
