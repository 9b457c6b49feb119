"""`scripts/evaluate.py`: the paper's five cases, VT and EKF on each, metrics, figures, report.

Each case is flown once per sensor variant (the paper's noise, and noise-free sensors: see the
report for why both), both estimators run on the same log, and every number in results.json
comes from that run.  Paths: flights are single (one log per case); the Monte-Carlo sweep runs
this function once per seed through Hydra's multirun.
"""

from __future__ import annotations

import copy
import inspect
import json
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
from joblib import Parallel, delayed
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
from .consistency import consistency
from .metrics import error_stats, final_window, series_stats, step_response, window_mask
from .report import write_report


def case_config(name: str, seed, duration) -> dict:
    # Hydra's search path of the running app: a user's DIR/case/NAME.yaml with
    # hydra.searchpath=[file://DIR] is found as the shipped cases are
    """The case's config (conf/case/NAME.yaml or a user's) with seed and duration [s] overridden
    where given."""
    case = load_group_option("case", name, "cases")
    if seed is not None:
        case["seed"] = int(seed)
    return fit_to_duration(case, duration)  # windows and step fitted, with a notice


def estimator_config(cfg: dict, name: str, case: dict, variant: dict) -> dict:
    """The estimator's config for this case and variant: the paper sets V of Eq. (33) from the
    case's turbulence sigma (EKF), and a variant may override any key (e.g. what state the VT
    reads, `estimator_overrides: {vt: {use_true_state: true}}`)."""
    if name not in cfg:
        raise ConfigError(
            "estimators",
            f"no config for estimator {name!r}: add `estimator@{name}: ...` to defaults",
        )
    ec = copy.deepcopy(cfg[name])
    if ec.get("name") in ("ekf", "ekf_scheduled") and cfg.get("ekf_turbulence_from_case", True):
        turb = case.get("wind", {}).get("turbulence") or {}
        ec["turbulence_sigma_mps"] = list(turb.get("sigma_mps", [0.0, 0.0, 0.0]))
    if "accel_sigma_mps2" in ec:  # design R: the nominal sensor, also in the noise-free variant
        ec["accel_sigma_mps2"] = cfg["sensors"]["accel_sigma_mps2"]
    ec.update((variant.get("estimator_overrides") or {}).get(name) or {})
    return ec


def score_case(case: dict, log, estimates: dict, final_s: float = 5.0) -> dict:
    """Scores of each estimate against the true wind over the case's window: rmse, max and mean
    errors [m/s], final-window errors over final_s [s]."""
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
        if "wind_std" in est.extra:  # estimators with a posterior: its 2-sigma coverage, NEES
            cov = est.extra.get("wind_cov")
            entry.update(
                consistency(
                    t[mask],
                    w[mask],
                    truth[mask],
                    est.extra["wind_std"][mask],
                    None if cov is None else cov[mask],
                )
            )
        if case.get("step_time_s") is not None:
            final = float(truth[-1, 2])
            band = float(case.get("settle_band_mps", 0.05))
            entry.update(step_response(t, w[:, 2], case["step_time_s"], final, band))
        out[name] = entry
    return out


def noise_free(sensors_cfg: dict) -> bool:
    """True when every sensor sigma is zero."""
    return all(float(v) == 0.0 for k, v in sensors_cfg.items() if "sigma" in k)


def _noise_key(sensors_cfg: dict) -> str:
    """Flights depend on the sensor sigmas, not on which state an estimator reads."""
    return json.dumps({k: v for k, v in sorted(sensors_cfg.items()) if k != "vt_uses_true_state"})


class _Runs:
    """Flights and estimates shared across variants: a variant that differs from another only in
    what an estimator reads reuses the other's flights and every estimate that is the same."""

    def __init__(self, cfg: dict, params, coefs, cases: dict):
        self.cfg, self.params, self.coefs, self.cases = cfg, params, coefs, cases
        self.flights, self.estimates = {}, {}

    def flight(self, name: str, sensors_cfg: dict):
        key = (_noise_key(sensors_cfg), name)
        if key not in self.flights:
            case = self.cases[name]
            setup = Setup.from_config({**self.cfg, "sensors": sensors_cfg, "case": case})
            start = time.perf_counter()
            log = fly(setup, progress=False).log
            self.flights[key] = (case, log, time.perf_counter() - start)
        return self.flights[key]

    def estimate(self, flight_key, est_cfg: dict, log):
        key = (flight_key, json.dumps(est_cfg, sort_keys=True, default=str))
        if key not in self.estimates:
            sensors = SensorNoise.from_config(self.cfg["sensors"])
            estimator = build_estimator(est_cfg, self.params, sensors, self.coefs)
            (self.estimates[key],) = estimate(estimator, log)
        return self.estimates[key]


def run_case(cfg: dict, variant: dict, name: str, runs: _Runs, out_dir: Path) -> dict:
    """One case in one sensor variant: fly, estimate, score (errors [m/s], wall times [s]) and
    draw; returns the case's results."""
    sensors_cfg = {**cfg["sensors"], **(variant.get("sensors") or {})}
    sensors = SensorNoise.from_config(sensors_cfg)
    est_names = list(variant.get("estimators") or cfg["estimators"])
    case, log, sim_wall = runs.flight(name, sensors_cfg)
    fkey = (_noise_key(sensors_cfg), name)
    estimates = {
        est: runs.estimate(fkey, estimator_config(cfg, est, case, variant), log)
        for est in est_names
    }
    res = score_case(case, log, estimates, float(cfg.get("final_window_s", 5.0)))
    res["sim_wall_time_s"] = sim_wall
    res["bound"] = mean_wind_bound(
        runs.coefs, runs.params, log, case["window_s"], sensors.accel_sigma
    )
    case_figure(name, case, log, estimates, variant, out_dir)
    return res


def case_job(cfg: dict, variants: list, name: str, case: dict, out_dir: Path) -> dict:
    """The given variants of one case (a unit of work: `_tasks` keeps variants that share an
    estimate together, and they share the case's flights); {variant name: results}."""
    from ..tasks.common import setup_torch

    setup_torch()  # one torch thread in a worker process too
    params = VehicleParams.from_config(cfg["vehicle"])
    runs = _Runs(cfg, params, _coefficients(cfg, params), {name: case})
    return {v["name"]: run_case(cfg, v, name, runs, out_dir) for v in variants}


_COEFFICIENTS: dict = {}  # (kind, checkpoints, vehicle digest) -> coefficient set


def _coefficients(cfg: dict, params):
    """The run's coefficient set, loaded once per process (a worker runs several units; the
    operating schedule the estimators build is memoised on the set, ~0.05 s a unit)."""
    kind, ckpt = cfg.get("coefficients", "networks"), cfg.get("checkpoints")
    key = (kind, None if ckpt is None else str(ckpt), params.digest())
    if key not in _COEFFICIENTS:
        _COEFFICIENTS[key] = coefficient_set(kind, params, ckpt)
    return _COEFFICIENTS[key]


def _estimate_keys(cfg: dict, variant: dict, case: dict) -> set:
    """The (flight, estimator config) keys of `_Runs.estimate` that the variant asks for."""
    sensors = _noise_key({**cfg["sensors"], **(variant.get("sensors") or {})})
    names = variant.get("estimators") or cfg["estimators"]
    return {
        (sensors, json.dumps(estimator_config(cfg, e, case, variant), sort_keys=True, default=str))
        for e in names
    }


def _tasks(cfg: dict, variants: list, cases: dict) -> list:
    """(case name, [variants]) units of work, the most work first: each case's variants apart
    (a flight costs ~0.1 s to fly again) except those that share an estimate, which stay in
    one unit so that it is computed once.  Work: the case's duration times its estimates (5
    cases on 2 processes left one idle for the last case; 15 units balance)."""
    out = []
    for name, case in cases.items():
        groups = []  # [(keys, variants)], merged where the keys meet
        for v in variants:
            keys, members = _estimate_keys(cfg, v, case), [v]
            for g in [g for g in groups if g[0] & keys]:
                groups.remove(g)
                keys, members = keys | g[0], g[1] + members
            groups.append((keys, members))
        for keys, members in groups:
            order = [v for v in variants if v in members]  # the config's order
            out.append((float(case["duration_s"]) * len(keys), name, order))
    out.sort(key=lambda w: -w[0])  # stable: ties keep the config's order
    return [(name, members) for _, name, members in out]


def case_figure(name, case, log, estimates, variant, out_dir: Path):
    """Figure of one case: true and estimated wind [m/s] against time [s] (with airspeed for case
    2), saved into out_dir."""
    extra = ()
    if name == "case2":
        speed = np.linalg.norm(log.state_true[:, :3], axis=1)
        extra = (("altitude [m]", -log.state_true[:, 11]), ("speed [m/s]", speed))
    suffix = "" if variant.get("primary") else f"_{variant['name']}"
    kwargs = {}
    if "std" in inspect.signature(wind_figure).parameters:
        kwargs["std"] = {
            k: e.extra["wind_std"] for k, e in estimates.items() if "wind_std" in e.extra
        }
    wind_figure(
        log.t,
        log.wind_true,
        {k: e.wind for k, e in estimates.items()},
        out_dir / f"{name}{suffix}.png",
        title=f"{name} ({variant['name']} sensors): {case.get('description', '')}",
        extra_panels=extra,
        **kwargs,
    )


def _case_results(cfg, tasks: list, cases: dict, out_dir: Path, n_jobs: int):
    """((case, variants), {variant: results}) of each unit of `tasks` (`_tasks`) as it comes:
    in n_jobs processes forked from this one where the platform forks (they start with its
    imports: torch, scipy, matplotlib, the compiled kernels; joblib's loky workers, fresh
    interpreters, took ~7 s each to import them again), else joblib's; n_jobs 1 (or one
    unit): in this process."""
    args = [(cfg, members, n, cases[n], out_dir) for n, members in tasks]
    n_jobs = min(n_jobs, len(args))
    if n_jobs > 1 and "fork" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(n_jobs, mp_context=ctx) as pool:
            yield from zip(tasks, pool.map(case_job, *zip(*args, strict=True)), strict=True)
        return
    parallel = Parallel(n_jobs=n_jobs, return_as="generator")
    yield from zip(tasks, parallel(delayed(case_job)(*a) for a in args), strict=True)


def evaluate(cfg, out_dir: Path) -> dict:
    """The paper's cases end to end for every sensor variant: results JSON, tables and figures into
    out_dir (errors in m/s, times in s)."""
    cfg = to_plain(cfg)
    out_dir = Path(out_dir)
    names = list(cfg.get("cases") or [])
    if not names:
        raise ConfigError("cases", "give at least one case, e.g. cases=[case3]")
    variants = list(cfg.get("variants") or [{"name": "paper", "sensors": {}}])
    variants[0] = {**variants[0], "primary": True}
    # resolved here, before anything runs: a bad name fails at once, and the worker processes
    # need not see this app's Hydra search path (a user's own case folder)
    cases = {n: case_config(n, cfg.get("seed"), cfg.get("duration_s")) for n in names}
    cfg["estimators"] = list(cfg.get("estimators") or ["vt", "ekf"])
    for variant in variants:  # and on an estimator without a config
        for est in list(variant.get("estimators") or cfg["estimators"]):
            if not isinstance(cfg.get(est), dict):
                raise ConfigError(
                    "estimators", f"{est!r} has no config: add `estimator@{est}: ...` to defaults"
                )
    cfg["final_window_s"] = number(cfg, "final_window_s", lo=0.0, strict_lo=True)
    n_jobs = int(number(cfg, "n_jobs", lo=1))
    params = VehicleParams.from_config(cfg["vehicle"])  # a bad vehicle or checkpoint fails here,
    _coefficients(cfg, params)  # not in a worker (which, forked, starts with it loaded)
    start = time.perf_counter()
    out = {
        "seed": cfg.get("seed"),
        "coefficients": cfg.get("coefficients", "networks"),
        "versions": versions(),
        "variants": {},
    }
    by_case = {n: {} for n in names}
    tasks = _tasks(cfg, variants, cases)
    with tqdm(total=len(tasks), desc="evaluate", unit="case-variant") as bar:
        for (name, _), res in _case_results(cfg, tasks, cases, out_dir, n_jobs):
            by_case[name].update(res)
            bar.update(1)
    for variant in variants:
        out["variants"][variant["name"]] = {
            "sensors": variant.get("sensors") or {},
            "estimator_overrides": variant.get("estimator_overrides") or {},
            "noise_free": noise_free({**cfg["sensors"], **(variant.get("sensors") or {})}),
            "cases": {n: by_case[n][variant["name"]] for n in names},
        }
    out["primary_variant"] = variants[0]["name"]
    out["cases"] = out["variants"][variants[0]["name"]]["cases"]
    out["checks"] = {
        v: paper_checks(out["variants"][v]["cases"], cfg["paper"], cfg.get("paper_bar_of"))
        for v in out["variants"]
    }
    out["wall_time_s"] = time.perf_counter() - start
    write_json(out_dir / "results.json", out)
    write_report(out, cfg["paper"], out_dir / "report.md")
    return out
