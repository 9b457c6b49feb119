"""`scripts/estimate.py`: run VT or EKF on a flight log, write the estimate and a figure."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from ..atomic import write_json
from ..config import number, to_plain
from ..errors import ConfigError
from ..flight.logio import read_log
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams

_log = logging.getLogger(__name__)


def score_mask(t, start: float) -> np.ndarray:
    """Samples with t >= start [s]; a log that ends before ``start`` is refused (ConfigError
    naming score_from_s) rather than scored over another window than the one asked for."""
    keep = t >= start
    if not keep.any():
        raise ConfigError(
            "score_from_s",
            f"{start} s is past the end of the log ({t[-1]:.3f} s); "
            "set score_from_s below the log's duration (score_from_s=0 scores the whole record)",
        )
    return keep


def scores(t, est, truth, start: float) -> dict:
    """rmse [m/s] and mean estimate / truth [m/s] over t >= start [s] (the score window)."""
    keep = score_mask(t, start)
    out = {
        "score_window_s": [float(t[keep][0]), float(t[keep][-1])],
        "mean_est_mps": est[keep].mean(0).tolist(),
    }
    if truth is None:  # a real flight: nothing to score against
        out.update(rmse_mps=None, mean_true_mps=None)
        return out
    err = est[keep] - truth[keep]
    out["rmse_mps"] = np.sqrt((err**2).mean(0)).tolist()
    out["mean_true_mps"] = truth[keep].mean(0).tolist()
    return out


def vehicle_mismatch(log, params: VehicleParams) -> str | None:
    """A simulated log records the digest of the vehicle that flew it: when it is not the
    estimator's vehicle, say so in one warning line (and estimate.json) instead of silently
    estimating with the wrong model.  None when they agree or the log does not say."""
    flown = (log.meta or {}).get("vehicle_digest")
    if not flown or flown == params.digest():
        return None
    note = (
        f"the log was flown by vehicle {flown}, the estimator models {params.digest()}: "
        "pass the log's vehicle config (vehicle=... or vehicle.* overrides) or expect a biased wind"
    )
    _log.warning(note)
    return note


def run(cfg, out_dir: Path) -> dict:
    """Estimate the wind [m/s, NED] of one logged flight (cfg['log']) and write estimate.npz and the
    scores [m/s] into out_dir."""
    cfg = to_plain(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    name = cfg["estimator"].get("name")
    log = read_log(cfg["log"], estimators=(name,) if name in ("vt", "ekf") else ("vt", "ekf"))
    start = number(cfg, "score_from_s", lo=0.0)
    score_mask(log.t, start)  # refuse before the estimate runs
    # imported once the log is read: a missing or refused log costs the command ~5 CPU-s less
    # (the estimators' scipy parts, scipy.stats and matplotlib)
    from ..estimation.factory import build_estimator, coefficient_set, estimate
    from ..estimation.figures import wind_figure
    from ..estimation.fit_check import model_fit
    from ..evaluation.consistency import estimate_report

    vehicle_note = vehicle_mismatch(log, params)
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    estimator = build_estimator(cfg["estimator"], params, sensors, coefs)
    (est,) = estimate(estimator, log)
    out_dir = Path(out_dir)
    est.save(out_dir / "estimate.npz")
    result = {
        "estimator": est.estimator,
        "log": str(cfg["log"]),
        "wall_time_s": est.diagnostics["wall_time_s"],
        **scores(est.t, est.wind, log.wind_true, start),
        "diagnostics": est.diagnostics,
        "vehicle_mismatch": vehicle_note,
        # bias alarm: does the model fit the log at this wind? (one warning line if not)
        "model_fit": model_fit(estimator, log, est, sensors, cfg.get("fit_check")),
    }
    report = estimate_report(est, log.wind_true, start, out_dir)  # coverage, NEES, PSD figure
    if report is not None:
        result["consistency"] = report
    wind_figure(
        est.t,
        log.wind_true,
        {est.estimator: est.wind},
        out_dir / "estimate.png",
        title=f"{est.estimator.upper()} on {Path(cfg['log']).name}",
        std={est.estimator: est.extra["wind_std"]} if "wind_std" in est.extra else None,
    )
    write_json(out_dir / "estimate.json", result)
    return result
