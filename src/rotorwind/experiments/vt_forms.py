"""The VT co-state forms side by side on the case-1 step (MODELING.md s.9, docs/vt_forms.md)."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np

from ..atomic import write_json
from ..config import to_plain
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..evaluation.metrics import step_response
from ..flight.figures import plt, save_figure
from ..flight.run import Setup, fly
from ..flight.sensors import ZERO_NOISE, SensorNoise
from ..vehicle.params import VehicleParams


def compare_forms(cfg, out_dir: Path) -> dict:
    """The VT co-state forms on the case-1 step: step-response settling [s] and overshoot [m/s] of
    each, JSON and figure into out_dir."""
    cfg = to_plain(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    design = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    variants = {"paper": cfg["sensors"]}
    if cfg.get("noise_free", True):
        variants["noise_free"] = {**cfg["sensors"], **ZERO_NOISE}
    t_step = float(cfg["case"]["step_time_s"])
    out = {"step_time_s": t_step, "variants": {}}
    fig, axes = plt.subplots(
        2, len(variants), figsize=(6 * len(variants), 6), squeeze=False, sharex=True
    )
    for col, (vname, sensors) in enumerate(variants.items()):
        log = fly(Setup.from_config({**cfg, "sensors": sensors}), progress=False).log
        truth = log.wind_true
        res = {}
        axes[0, col].plot(log.t, truth[:, 2], "k:", label="true")
        axes[1, col].plot(log.t, truth[:, 0], "k:", label="true")
        for form, fcfg in cfg["forms"].items():
            (est,) = estimate(build_estimator(copy.deepcopy(fcfg), params, design, coefs), log)
            w = est.wind
            res[form] = {
                **step_response(
                    log.t,
                    w[:, 2],
                    t_step,
                    float(truth[-1, 2]),
                    float(cfg["case"].get("settle_band_mps", 0.05)),
                ),
                "max_abs_err_mps": np.abs(w - truth).max(0).tolist(),
                "wall_time_s": est.diagnostics["wall_time_s"],
            }
            axes[0, col].plot(log.t, w[:, 2], label=form)
            axes[1, col].plot(log.t, w[:, 0], label=form)
        axes[0, col].set_title(f"case 1, {vname} sensors")
        axes[0, col].set_ylabel("w_g [m/s]")
        axes[1, col].set_ylabel("u_g [m/s]")
        axes[1, col].set_xlabel("t [s]")
        axes[0, col].legend(fontsize=8)
        for a in axes[:, col]:
            a.grid(alpha=0.3)
        out["variants"][vname] = res
    fig.tight_layout()
    save_figure(fig, Path(out_dir) / "vt_forms.png")
    write_json(Path(out_dir) / "vt_forms.json", out)
    return out
