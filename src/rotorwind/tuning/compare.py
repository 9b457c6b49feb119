"""The constants before the study against the shipped (tuned) ones, on the tuning set, both
variants, in one process (so on the same cached logs):

    python -m rotorwind.tuning.compare [OUT.json] [estimator ...]

prints one line per (estimator, variant, setting) and writes the table (docs/tuning/compare.json).
"""

from __future__ import annotations

import sys
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from ..atomic import write_json
from ..config import to_plain
from ..paths import CONF_DIR
from ..tasks.common import setup_torch
from .trial import run_trial

VARIANTS = ("realistic", "noise_free")


def previous() -> dict:
    """The pre-study constants per estimator (conf/tuning_compare/previous.yaml)."""
    return to_plain(OmegaConf.load(CONF_DIR / "tuning_compare" / "previous.yaml"))


def compare(estimators=("vt", "ekf"), out: Path | None = None) -> list[dict]:
    """J and the per-flight terms of the previous and the shipped constants [m/s]; the rows so
    far are written to out after each trial (a long comparison leaves what it has)."""
    rows = []
    for est in estimators:
        for variant in VARIANTS:
            overrides = [f"estimator={est}", f"variant={variant}"]
            with initialize_config_dir(str(CONF_DIR), version_base=None):
                cfg = to_plain(compose("tune", overrides=overrides))
            for setting, values in (("previous", previous().get(est, {})), ("shipped", {})):
                trial = run_trial({**cfg, "estimator": {**cfg["estimator"], **values}})
                row = {"estimator": est, "variant": variant, "setting": setting, **trial}
                rows.append(row)
                if out is not None:
                    write_json(out, rows)
                print(
                    f"{est:4s} {variant:10s} {setting:8s} J = {trial['objective_mps']:.4f} m/s",
                    flush=True,
                )
    return rows


if __name__ == "__main__":
    setup_torch()
    args = sys.argv[1:]
    out = Path(args[0]) if args else Path("docs/tuning/compare.json")
    compare(tuple(args[1:]) or ("vt", "ekf"), out)
