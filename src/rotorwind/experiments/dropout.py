"""How much a sensor dropout moves the estimate: the same flight with and without a gap."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ..atomic import write_json
from ..config import to_plain
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..estimation.figures import wind_figure
from ..flight.log import FlightLog
from ..flight.run import Setup, fly
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams


def with_gap(log: FlightLog, gap) -> FlightLog:
    """A copy whose measurements (state, accelerometer, controls) are NaN inside the gap."""
    out = copy.deepcopy(log)
    inside = (log.t >= gap[0]) & (log.t <= gap[1])
    for name in ("state", "accel", "controls"):
        getattr(out, name)[inside] = np.nan
    if out.state_true is not None:  # the VT reads the exact state: drop it as well
        out.state_true[inside] = np.nan
    return out


def dropout_study(cfg, out_dir: Path) -> dict:
    """Case 3 with every measurement lost for a window [s], with and without the dropout: wind
    errors [m/s] and figure into out_dir."""
    cfg = to_plain(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    log = fly(Setup.from_config(cfg), progress=False).log
    gap = [float(g) for g in cfg["gap_s"]]
    gapped = with_gap(log, gap)
    after = log.t >= gap[1] + float(cfg.get("after_s", 1.0))
    out = {"gap_s": gap, "case": cfg["case"]["name"], "estimators": {}}
    series = {}
    for name in ("vt", "ekf"):
        est = build_estimator(cfg[name], params, sensors, coefs)
        (clean,), (holed,) = estimate(est, log), estimate(est, gapped)
        shift = holed.wind[after].mean(0) - clean.wind[after].mean(0)
        out["estimators"][name] = {
            "mean_shift_after_gap_mps": shift.tolist(),
            "max_abs_shift_after_gap_mps": float(np.abs(shift).max()),
            "covered_fraction": float(holed.covered.mean()),
            "uncovered_samples": int((~holed.covered).sum()),
        }
        series[f"{name}"] = clean.wind
        series[f"{name} (gap)"] = holed.wind
    wind_figure(
        log.t,
        log.wind_true,
        series,
        Path(out_dir) / "dropout.png",
        title=f"{out['case']}: dropout {gap} s",
    )
    write_json(Path(out_dir) / "dropout.json", out)
    return out
