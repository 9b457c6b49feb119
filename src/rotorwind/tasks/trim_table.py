"""`scripts/trim_table.py`: level trim and open/closed-loop stability against speed."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..atomic import write_json, write_text
from ..config import to_plain
from ..flight.lqr import LQRConfig, StabilityAugmentation
from ..vehicle.dynamics import AnalyticLoads, VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.trim import trim_level


def trim_rows(cfg) -> list[dict]:
    """Level trims over the configured airspeeds [m/s]: attitude and controls [deg], inflow [m/s],
    power [kW], eigenvalues [1/s]."""
    cfg = to_plain(cfg)
    P = VehicleParams.from_config(cfg["vehicle"])
    model = VehicleModel(P, AnalyticLoads(P))
    rows = []
    for V in cfg["speeds_mps"]:
        tr = trim_level(model, float(V), float(cfg["altitude_m"]))
        sas = StabilityAugmentation(model, tr, LQRConfig.from_config(cfg["controller"], V))
        rows.append(
            {
                "speed_mps": float(V),
                "theta_deg": math.degrees(tr.theta),
                "dC_deg": math.degrees(tr.controls[2]),
                "dB_deg": math.degrees(tr.controls[1]),
                "dA_deg": math.degrees(tr.controls[0]),
                "dP_deg": math.degrees(tr.controls[3]),
                "v_R_mps": float(tr.aux["v_R"]),
                "k": float(tr.aux["k"]),
                "gamma": float(tr.aux["gamma"]),
                "power_kW": float(tr.aux["power"]) / 1e3,
                "residual": tr.residual_norm,
                "open_loop_max_real_eig": float(np.max(sas.open_loop_eigenvalues().real)),
                "closed_loop_max_real_eig": float(np.max(sas.closed_loop_eigenvalues().real)),
            }
        )
    return rows


def markdown(rows) -> str:
    """Markdown table of `trim_rows` (V [m/s], angles [deg], power [kW], max Re(eig) [1/s])."""
    head = (
        "| V [m/s] | theta [deg] | dC [deg] | dB [deg] | v_R [m/s] | k | gamma | power [kW] "
        "| trim residual | max Re(eig) open | max Re(eig) LQR |\n|" + "---|" * 11 + "\n"
    )
    body = "".join(
        f"| {r['speed_mps']:.0f} | {r['theta_deg']:.2f} | {r['dC_deg']:.2f} | {r['dB_deg']:.3f} | "
        f"{r['v_R_mps']:.2f} | {r['k']:.3f} | {r['gamma']:.4f} | {r['power_kW']:.2f} | "
        f"{r['residual']:.1e} | {r['open_loop_max_real_eig']:+.3f} | "
        f"{r['closed_loop_max_real_eig']:+.3f} |\n"
        for r in rows
    )
    return head + body


def run(cfg, out_dir: Path) -> list[dict]:
    """Write the trim table (trim_table.json, trim_table.md) into out_dir and return its rows."""
    rows = trim_rows(cfg)
    write_json(Path(out_dir) / "trim_table.json", rows)
    write_text(Path(out_dir) / "trim_table.md", markdown(rows))
    return rows
