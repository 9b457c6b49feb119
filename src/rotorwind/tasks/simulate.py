"""`scripts/simulate.py`: fly one case, write the log, its figure and a summary."""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from ..atomic import write_json
from ..errors import ConfigError
from ..flight.figures import flight_figure
from ..flight.logio import write_table
from ..flight.plan import plan_summary
from ..flight.run import Setup, fly

LOG_FORMATS = ("npz", "csv", "parquet")


def summarise(flight, wall: float, plan_limits=None) -> dict:
    """summary.json: trim, LQR, speed/altitude ranges, wind statistics, times [SI]; with a plan,
    the flown plan (`flight.plan.plan_summary`)."""
    log, trim, sas = flight.log, flight.trim, flight.sas
    speed = np.linalg.norm(log.state_true[:, :3], axis=1)
    alt = -log.state_true[:, 11]
    out = {
        "case": log.meta["case"],
        "trim": {
            "residual_norm": trim.residual_norm,
            "theta_deg": math.degrees(trim.theta),
            "controls_rad": list(trim.controls),
            "v_R_mps": float(trim.aux["v_R"]),
            "k": float(trim.aux["k"]),
            "gamma": float(trim.aux["gamma"]),
            "power_W": float(trim.aux["power"]),
        },
        "open_loop_max_real_eig": float(np.max(sas.open_loop_eigenvalues().real)),
        "closed_loop_max_real_eig": float(np.max(sas.closed_loop_eigenvalues().real)),
        "lqr_refreshes": flight.result.refreshes,
        "speed_mps": {"min": float(speed.min()), "max": float(speed.max())},
        "altitude_m": {"min": float(alt.min()), "max": float(alt.max())},
        "wind_mean_mps": log.wind_true.mean(0).tolist(),
        "wind_std_mps": log.wind_true.std(0).tolist(),
        "sim_time_s": float(log.t[-1]),
        "wall_time_s": wall,
        "sim_loop_wall_time_s": flight.result.wall_time,
    }
    if flight.reference is not None:
        out["plan"] = plan_summary(
            flight.reference, log.t, log.state_true, log.state_dot_true, plan_limits
        )
    return out


def run(cfg, out_dir: Path) -> dict:
    """Validate everything first (nothing is written for a bad config), then fly and write."""
    fmt = str(cfg.get("log_format", "npz"))
    if fmt not in LOG_FORMATS:
        raise ConfigError("log_format", f"unknown format {fmt!r}; one of {LOG_FORMATS}")
    setup = Setup.from_config(cfg)
    start = time.perf_counter()
    flight = fly(setup, progress=bool(cfg.get("progress", True)))
    wall = time.perf_counter() - start
    out_dir = Path(out_dir)
    log_path = out_dir / f"flight.{fmt}"
    if fmt == "npz":
        flight.log.save(log_path)
    else:
        write_table(flight.log, log_path)
    summary = summarise(flight, wall, setup.plan_limits)
    summary["log"] = str(log_path)
    flight_figure(flight.log, out_dir / "flight.png")
    write_json(out_dir / "summary.json", summary)
    return summary
