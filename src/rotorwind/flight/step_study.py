"""How much the RK4 step moves the flights and the wind estimates (issue 14: 100 Hz or 200 Hz).

    python -m rotorwind.flight.step_study OUT.json [duration_s] [dt_a] [dt_b]

Each of the five cases is flown at the two steps (same seeds; the wind record's grid,
sim.wind_sample_s, does not depend on dt, so both flights see the same wind and the difference
is the integrator's), and the evaluation (`evaluation.evaluate`, realistic sensors, VT and
smoother, cases shortened to duration_s) is run on each.  Written: per case the max |state
difference| per channel over the whole flight, and per paper check the value at both steps,
its move and the move as a fraction of the check's bar.
"""

from __future__ import annotations

import json
import sys
import tempfile

import numpy as np
from hydra import compose, initialize_config_dir

from ..paths import CONF_DIR
from ..vehicle.dynamics import STATE_NAMES

CASES = ("case1", "case2", "case3", "case4", "case5")
VARIANT = "variants=[{name:realistic,sensors:{},estimator_overrides:{vt:{use_true_state:false}}}]"


def _cfg(name: str, overrides: list[str]):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(name, overrides=overrides)


def state_differences(dt_a: float, dt_b: float, duration: float | None = None) -> dict:
    """Per case: max |x_a - x_b| per state channel and for the controls and accelerometer."""
    from .run import Setup, fly

    out = {}
    for case in CASES:
        res = []
        for dt in (dt_a, dt_b):
            over = [f"case={case}", f"sim.dt_s={dt}"]
            if duration is not None:
                over.append(f"case.duration_s={duration}")
            res.append(fly(Setup.from_config(_cfg("simulate", over)), progress=False).result)
        a, b = res
        d = np.abs(a.state - b.state).max(0)
        out[case] = {
            **{n: float(v) for n, v in zip(STATE_NAMES, d, strict=True)},
            "controls": float(np.abs(a.controls - b.controls).max()),
            "accel": float(np.abs(a.accel - b.accel).max()),
            "wind": float(np.abs(a.wind - b.wind).max()),
        }
    return out


def estimate_moves(dt_a: float, dt_b: float, duration: float) -> list[dict]:
    """The VT's and smoother's error metrics' moves [m/s] per case, and the paper checks at
    both steps: values, move, move / bar."""
    from ..evaluation.evaluate import evaluate

    checks, cases = [], []
    for dt in (dt_a, dt_b):
        over = [f"sim.dt_s={dt}", f"duration_s={duration}", "estimators=[vt,smoother]", VARIANT]
        with tempfile.TemporaryDirectory() as tmp:
            res = evaluate(_cfg("evaluate", over), tmp)
        checks.append(res["checks"]["realistic"])
        cases.append(res["variants"]["realistic"]["cases"])
    metrics = {  # every case (case 5 has no paper bar): max move over the components [m/s]
        f"{case} {est} {m}": float(
            np.max(np.abs(np.subtract(cases[0][case][est][m], cases[1][case][est][m])))
        )
        for case in CASES
        for est in ("vt", "smoother")
        for m in ("mean_err_mps", "max_abs_err_mps", "rmse_mps")
    }
    return metrics, [
        {
            "name": a["name"],
            "bar": a["bar"],
            "value_a": a["value"],
            "value_b": b["value"],
            "move": abs(a["value"] - b["value"]),
            "move_over_bar": abs(a["value"] - b["value"]) / a["bar"],
        }
        for a, b in zip(*checks, strict=True)
    ]


def main(argv: list[str]) -> None:
    out = argv[0]
    duration = float(argv[1]) if len(argv) > 1 else 20.0
    dt_a = float(argv[2]) if len(argv) > 2 else 0.005
    dt_b = float(argv[3]) if len(argv) > 3 else 0.01
    res = {
        "dt_a_s": dt_a,
        "dt_b_s": dt_b,
        "states_full_flights": state_differences(dt_a, dt_b),
        "checks_duration_s": duration,
    }
    res["metric_moves_mps"], res["checks"] = estimate_moves(dt_a, dt_b, duration)
    with open(out, "w") as fh:
        json.dump(res, fh, indent=1)
    worst = max(res["checks"], key=lambda c: c["move_over_bar"])
    print(f"largest move: {worst['name']}: {worst['move']:.3g} = {worst['move_over_bar']:.3g} bar")


if __name__ == "__main__":
    main(sys.argv[1:])
