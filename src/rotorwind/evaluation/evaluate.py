"""`scripts/evaluate.py`: the paper's five cases, VT and EKF on each, metrics, figures, report.

Each case is flown once per sensor variant (the paper's noise, and noise-free sensors: see the
report for why both), both estimators run on the same log, and every number in results.json
comes from that run.  Paths: flights are single (one log per case); the Monte-Carlo sweep runs
this function once per seed through Hydra's multirun.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..atomic import write_json
from ..config import number, to_plain
from ..errors import ConfigError
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..estimation.figures import wind_figure
from ..flight.cases import fit_to_duration
from ..flight.run import Setup, fly, versions
from ..flight.sensors import SensorNoise
from ..paths import load_group_option
from ..vehicle.params import VehicleParams
from .bounds import mean_wind_bound
from .checks import paper_checks
from .metrics import error_stats, final_window, series_stats, step_response, window_mask
from .report import write_report

ESTIMATORS = ("vt", "ekf")


def case_config(name: str, seed, duration) -> dict:
    # Hydra's search path of the running app: a user's DIR/case/NAME.yaml with
    # hydra.searchpath=[file://DIR] is found as the shipped cases are
    case = load_group_option("case", name, "cases")
    if seed is not None:
        case["seed"] = int(seed)
    return fit_to_duration(case, duration)  # windows and step fitted, with a notice


def _ekf_config(base: dict, case: dict, from_case: bool) -> dict:
    """The paper sets V of Eq. (33) from the case's turbulence sigma (zero without turbulence)."""
    cfg = copy.deepcopy(base)
    if from_case:
        turb = case.get("wind", {}).get("turbulence") or {}
        cfg["turbulence_sigma_mps"] = list(turb.get("sigma_mps", [0.0, 0.0, 0.0]))
    return cfg


def score_case(case: dict, log, estimates: dict, final_s: float = 5.0) -> dict:
    t = log.t
    mask = window_mask(t, case["window_s"])
    truth = log.wind_true
    out = {
        "window_s": list(case["window_s"]),
        "seed": case["seed"],
        "truth": series_stats(truth[mask]),
    }
    for name, est in estimates.items():
        w = est.wind
        entry = {
            **series_stats(w[mask]),
            **error_stats(w[mask], truth[mask]),
            "wall_time_s": est.diagnostics["wall_time_s"],
            "diagnostics": est.diagnostics,
            **final_window(t, w, truth, final_s),
        }
        if case.get("step_time_s") is not None:
            final = float(truth[-1, 2])
            band = float(case.get("settle_band_mps", 0.05))
            entry.update(step_response(t, w[:, 2], case["step_time_s"], final, band))
        out[name] = entry
    return out


def run_variant(cfg: dict, variant: dict, names, coefs, params, bar, out_dir: Path) -> dict:
    sensors_cfg = {**cfg["sensors"], **(variant.get("sensors") or {})}
    sensors = SensorNoise.from_config(sensors_cfg)
    est_cfgs = {"vt": copy.deepcopy(cfg["vt"]), "ekf": cfg["ekf"]}
    est_cfgs["vt"]["accel_sigma_mps2"] = cfg["sensors"]["accel_sigma_mps2"]  # design R
    results = {}
    for name in names:
        case = case_config(name, cfg.get("seed"), cfg.get("duration_s"))
        bar.set_postfix_str(f"{variant['name']}:{name}")
        setup = Setup.from_config({**cfg, "sensors": sensors_cfg, "case": case})
        start = time.perf_counter()
        flight = fly(setup, progress=False)
        sim_wall = time.perf_counter() - start
        log = flight.log
        estimates = {}
        for est_name in ESTIMATORS:
            ec = (
                est_cfgs[est_name]
                if est_name == "vt"
                else _ekf_config(
                    est_cfgs["ekf"], case, bool(cfg.get("ekf_turbulence_from_case", True))
                )
            )
            estimator = build_estimator(ec, params, SensorNoise.from_config(cfg["sensors"]), coefs)
            (estimates[est_name],) = estimate(estimator, log)
        res = score_case(case, log, estimates, float(cfg.get("final_window_s", 5.0)))
        res["sim_wall_time_s"] = sim_wall
        res["bound"] = mean_wind_bound(coefs, params, log, case["window_s"], sensors.accel_sigma)
        results[name] = res
        extra = ()
        if name == "case2":
            speed = np.linalg.norm(log.state_true[:, :3], axis=1)
            extra = (("altitude [m]", -log.state_true[:, 11]), ("speed [m/s]", speed))
        suffix = "" if variant.get("primary") else f"_{variant['name']}"
        wind_figure(
            log.t,
            log.wind_true,
            {k: e.wind for k, e in estimates.items()},
            out_dir / f"{name}{suffix}.png",
            title=f"{name} ({variant['name']} sensors): {case.get('description', '')}",
            extra_panels=extra,
        )
        bar.update(1)
    return results


def evaluate(cfg, out_dir: Path) -> dict:
    cfg = to_plain(cfg)
    out_dir = Path(out_dir)
    names = list(cfg.get("cases") or [])
    if not names:
        raise ConfigError("cases", "give at least one case, e.g. cases=[case3]")
    variants = list(cfg.get("variants") or [{"name": "paper", "sensors": {}}])
    variants[0] = {**variants[0], "primary": True}
    for name in names:  # fail on a bad case name before anything runs
        case_config(name, cfg.get("seed"), cfg.get("duration_s"))
    cfg["final_window_s"] = number(cfg, "final_window_s", lo=0.0, strict_lo=True)
    params = VehicleParams.from_config(cfg["vehicle"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    start = time.perf_counter()
    out = {
        "seed": cfg.get("seed"),
        "coefficients": cfg.get("coefficients", "networks"),
        "versions": versions(),
        "variants": {},
    }
    with tqdm(total=len(names) * len(variants), desc="evaluate", unit="case") as bar:
        for variant in variants:
            cases = run_variant(cfg, variant, names, coefs, params, bar, out_dir)
            out["variants"][variant["name"]] = {
                "sensors": variant.get("sensors") or {},
                "cases": cases,
            }
    out["primary_variant"] = variants[0]["name"]
    out["cases"] = out["variants"][variants[0]["name"]]["cases"]
    out["checks"] = {
        v: paper_checks(out["variants"][v]["cases"], cfg["paper"]) for v in out["variants"]
    }
    out["wall_time_s"] = time.perf_counter() - start
    write_json(out_dir / "results.json", out)
    write_report(out, cfg["paper"], out_dir / "report.md")
    return out
