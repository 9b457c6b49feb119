"""The record of a tuning study, written by a Hydra callback when the sweep's last trial ends:
<sweep dir>/study.json (and the config's `record` path, e.g. docs/tuning/vt_realistic.json)."""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from ..atomic import write_json
from ..errors import RotorwindError
from .objective import __doc__ as OBJECTIVE_DOC

log = logging.getLogger(__name__)


def _trials(sweep_dir: Path) -> list[dict]:
    """Every trial.json under the sweep, in job order."""
    found = []
    for path in sweep_dir.glob("*/trial.json"):
        rec = json.loads(path.read_text())
        rec["job"] = int(path.parent.name) if path.parent.name.isdigit() else path.parent.name
        found.append(rec)
    return sorted(found, key=lambda r: str(r["job"]).zfill(8))


def study_record(sweep_dir: Path, config: DictConfig, wall_time_s: float | None) -> dict:
    """The study: search space, sampler, objective, every trial and the best one."""
    trials = _trials(sweep_dir)
    if not trials:
        raise RotorwindError(f"{sweep_dir}: no trial.json, nothing to record")
    best = min(trials, key=lambda r: r["objective_mps"])
    sweeper = OmegaConf.to_container(config.hydra.sweeper, resolve=True)
    return {
        "study": config.get("study"),
        "estimator": config.estimator.name,
        "variant": config.variant,
        "flights": list(config.flights),
        "objective": {
            **OmegaConf.to_container(config.objective, resolve=True),
            "definition": " ".join(OBJECTIVE_DOC.split()),
        },
        "sampler": sweeper.get("sampler"),
        "direction": sweeper.get("direction"),
        "search_space": sweeper.get("params"),
        "n_trials": len(trials),
        "wall_time_s": wall_time_s,
        "best": {k: best[k] for k in ("job", "params", "objective_mps", "flights", "estimator")},
        "trials": [
            {"job": r["job"], "params": r["params"], "objective_mps": r["objective_mps"]}
            for r in trials
        ],
    }


def record_from_dir(sweep_dir: Path, record: Path | None = None) -> dict:
    """The record of a sweep folder after the fact (an interrupted study: the trials that ended),
    from its first job's config; wall time from the first job's start to the last trial.json."""
    sweep_dir = Path(sweep_dir)
    first = min(sweep_dir.glob("*/.hydra/config.yaml"), default=None, key=lambda p: str(p))
    if first is None:
        raise RotorwindError(f"{sweep_dir}: no job folder, not a tuning sweep")
    config = OmegaConf.load(first)
    hydra_cfg = OmegaConf.load(first.parent / "hydra.yaml")
    config = OmegaConf.merge(config, {"hydra": hydra_cfg.hydra})
    stamps = [p.stat().st_mtime for p in sweep_dir.glob("*/trial.json")]
    starts = [p.stat().st_mtime for p in sweep_dir.glob("*/.hydra/config.yaml")]
    wall = max(stamps) - min(starts) if stamps else None
    rec = study_record(sweep_dir, config, wall)
    rec["interrupted"] = rec["n_trials"] < int(hydra_cfg.hydra.sweeper.n_trials)
    for path in (sweep_dir / "study.json", record):
        if path is not None:
            write_json(path, rec)
    (sweep_dir / "study.md").write_text(markdown(rec))
    return rec


def _fmt(value) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


def markdown(rec: dict) -> str:
    """The study in a few lines: best constants, objective, trials, sampler, per-flight terms."""
    wall = rec.get("wall_time_s")
    lines = [
        f"### {rec['study']}: {rec['estimator']}, {rec['variant']} sensors",
        "",
        f"{rec['n_trials']} trials, TPE seed {rec['sampler'].get('seed')}, "
        f"{'?' if wall is None else f'{wall:.0f}'} s; best objective "
        f"{rec['best']['objective_mps']:.4f} m/s (trial {rec['best']['job']}).",
        "",
        "| constant | search space | best |",
        "|---|---|---|",
        *(
            f"| `{k}` | `{rec['search_space'][k]}` | {_fmt(v)} |"
            for k, v in rec["best"]["params"].items()
        ),
        "",
        "| flight | rms [m/s] | max [m/s] | score [m/s] |",
        "|---|---|---|---|",
        *(
            f"| {name} | {f.get('rms_mps', float('nan')):.4f} | "
            f"{f.get('max_mps', float('nan')):.4f} | {f['score']:.4f} |"
            for name, f in rec["best"]["flights"].items()
        ),
    ]
    return "\n".join(lines) + "\n"


class StudyRecord(Callback):
    """On multirun end: write the study record to <sweep dir>/study.json and `record`."""

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        self.start = time.perf_counter()

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        wall = time.perf_counter() - self.start if hasattr(self, "start") else None
        rec = study_record(sweep_dir, config, wall)
        write_json(sweep_dir / "study.json", rec)
        (sweep_dir / "study.md").write_text(markdown(rec))
        if config.get("record"):
            write_json(Path(str(config.record)), rec)  # relative: to the working directory
        log.info(
            "study %s: best %.4f m/s (%s) -> %s",
            rec["study"],
            rec["best"]["objective_mps"],
            rec["best"]["params"],
            sweep_dir / "study.json",
        )


if __name__ == "__main__":  # python -m rotorwind.tuning.record SWEEP_DIR [RECORD.json]
    import sys

    args = [Path(a) for a in sys.argv[1:]]
    out = record_from_dir(args[0], args[1] if len(args) > 1 else None)
    print(markdown(out))
