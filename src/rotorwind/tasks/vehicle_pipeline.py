"""`scripts/vehicle_pipeline.py`: one vehicle through train, verify, fly and estimate.

Every stage after the trim check is its own run of the shipped script (train.py,
verify_surrogates.py, simulate.py, estimate.py) with the same vehicle config, the same Hydra
search path and the vehicle.* overrides of the pipeline's command line, so what the pipeline does
is what a user typing those commands gets.  Each runs in its own process, forked from a server
that has the imports done (`forked`: ~8 CPU-s a stage less than a fresh interpreter).  The
networks go to out_dir/checkpoints, never into the shipped checkpoints/; out_dir/pipeline.json
collects what each stage wrote.
"""

from __future__ import annotations

import json
import logging
import re
import shlex
import sys
from pathlib import Path

from ..atomic import write_json
from ..config import number, to_plain
from ..errors import ConfigError, RotorwindError
from ..paths import CHECKPOINT_DIR
from ..vehicle.params import VehicleParams
from . import forked
from .trim_table import trim_rows

log = logging.getLogger(__name__)


def _q(value) -> str:
    """A Hydra override value, quoted if it needs to be (a path with spaces, commas or '=')."""
    text = str(value)
    if re.fullmatch(r"[\w/.:+-]+", text):
        return text
    return "'" + text.replace("\\", "\\\\").replace("'", "\\'") + "'"


def _inherited(group: str) -> list[str]:
    """A config group's choice and its `group.*` edits on the pipeline's command line."""
    from hydra.core.hydra_config import HydraConfig

    hc = HydraConfig.get()
    out = [f"{group}={hc.runtime.choices[group]}"]
    return out + [o for o in hc.overrides.task if o.lstrip("+~").startswith(f"{group}.")]


def _searchpath() -> list[str]:
    """The pipeline's hydra.searchpath, for every stage (a user's vehicle or case folder)."""
    from hydra.core.hydra_config import HydraConfig

    sp = HydraConfig.get().searchpath
    return ["hydra.searchpath=[" + ",".join(_q(p) for p in sp) + "]"] if sp else []


def _overrides(cfg: dict, key: str) -> list[str]:
    extra = cfg.get(key) or []
    if not isinstance(extra, list) or not all(isinstance(o, str) for o in extra):
        raise ConfigError(key, f"expected a list of override strings, got {extra!r}")
    return extra


def _out_dirs(out_dir: Path, estimators: list) -> dict:
    out = out_dir.resolve()
    d = {k: out / k for k in ("checkpoints", "train", "verify", "flight")}
    d.update({f"estimate_{n}": out / f"estimate_{n}" for n in estimators})
    d["summary"] = out / "pipeline.json"
    if d["checkpoints"] == CHECKPOINT_DIR.resolve():
        raise ConfigError(
            "out_dir", f"{out}: its checkpoints/ would be the shipped networks; pick another folder"
        )
    return d


class Stages:
    """Runs the scripts one after the other; stops at the first that fails."""

    def __init__(self, scripts_dir: Path, inherited: list[str]):
        self.scripts_dir = Path(scripts_dir)
        self.inherited = inherited
        self.commands: list[str] = []

    def run(self, stage: str, script: str, args: list[str]) -> None:
        """Run scripts/<script>.py with the inherited overrides and args as one pipeline stage;
        RotorwindError if it fails."""
        cmd = [sys.executable, str(self.scripts_dir / f"{script}.py"), *self.inherited, *args]
        self.commands.append(shlex.join(cmd))
        log.info("%s: %s", stage, shlex.join(cmd))
        code = forked.run(cmd[1], cmd[2:], capture=False).returncode
        if code:
            raise RotorwindError(f"stage {stage!r} failed (exit status {code}): {shlex.join(cmd)}")


def _stage_args(cfg: dict, d: dict, speed: float, altitude: float, target: float) -> list:
    """(stage, script, overrides) of every stage after the trim check, in order."""
    ckpt = f"checkpoints={_q(d['checkpoints'])}"
    # the case's wind, flown at the networks' reference point (after the case.* edits: it wins)
    flight = [*_inherited("case"), f"case.speed_mps={speed}", f"case.altitude_m={altitude}"]
    train = [f"data.reference.speed_mps={speed}", f"data.reference.altitude_m={altitude}"]
    train += [f"target_pct={target}", f"export_dir={_q(d['checkpoints'])}"]
    stages = [
        ("train", "train", train, "train"),
        ("verify", "verify_surrogates", [ckpt, f"target_pct={target}"], "verify"),
        ("flight", "simulate", flight, "simulate"),
    ]
    log_file = f"log={_q(d['flight'] / 'flight.npz')}"
    for name in cfg["estimators"]:
        args = [f"estimator={name}", log_file, ckpt]
        stages.append((f"estimate_{name}", "estimate", args, "estimate"))
    return [
        (
            stage,
            script,
            [*args, f"hydra.run.dir={_q(d[stage])}", *_overrides(cfg, f"{k}_overrides")],
        )
        for stage, script, args, k in stages
    ]


def run(cfg, out_dir: Path, scripts_dir: Path) -> dict:
    """Run every stage for cfg.vehicle; write and return out_dir/pipeline.json."""
    cfg = to_plain(cfg)
    speed = number(cfg, "speed_mps", lo=0.0, hi=45.0)
    altitude = number(cfg, "altitude_m")
    target = number(cfg, "target_pct", lo=0.0, strict_lo=True)
    estimators = cfg.get("estimators")
    if not isinstance(estimators, list) or not estimators:
        raise ConfigError("estimators", f"expected a non-empty list, got {estimators!r}")
    d = _out_dirs(Path(out_dir), estimators)
    stages = _stage_args(cfg, d, speed, altitude, target)  # bad overrides fail before any run
    params = VehicleParams.from_config(cfg["vehicle"])
    # trim first: a vehicle that cannot fly level at this speed stops before minutes of training
    (trim,) = trim_rows({**cfg, "speeds_mps": [speed], "altitude_m": altitude})
    log.info("trim at %.1f m/s: theta %.2f deg, k %.3f", speed, trim["theta_deg"], trim["k"])
    st = Stages(scripts_dir, [*_inherited("vehicle"), *_searchpath()])
    for stage, script, args in stages:
        st.run(stage, script, args)
    summary = _summary(cfg, params, trim, d, st.commands)
    write_json(d["summary"], summary)
    return summary


def _read(path: Path) -> dict:
    return json.loads(path.read_text())


def _summary(cfg, params, trim, d, commands) -> dict:
    """What each stage wrote, in one place: trim, network errors, flight, estimates."""
    train = _read(d["train"] / "train_summary.json")
    ver = _read(d["verify"] / "verify.json")
    flight = _read(d["flight"] / "summary.json")
    est = {n: _read(d[f"estimate_{n}"] / "estimate.json") for n in cfg["estimators"]}
    return {
        "vehicle_digest": params.digest(),
        "out_dir": str(d["summary"].parent),
        "speed_mps": cfg["speed_mps"],
        "altitude_m": cfg["altitude_m"],
        "case": cfg["case"].get("name"),
        "trim": trim,
        "checkpoints": str(d["checkpoints"]),
        "training": {
            "passed": train["passed"],
            "wall_time_s": train["wall_time_s"],
            "max_err_pct": {k: v["max_err_pct"] for k, v in train["coefficients"].items()},
        },
        "verification": {
            "passed": ver["passed"],
            "derivatives_ok": ver["derivatives_ok"],
            "max_err_pct": {r["name"]: r["max_err_pct"] for r in ver["coefficients"]},
        },
        "flight": {k: flight.get(k) for k in ("log", "trim", "speed_mps", "altitude_m")},
        "estimates": {
            n: {k: e.get(k) for k in ("rmse_mps", "mean_est_mps", "mean_true_mps", "wall_time_s")}
            for n, e in est.items()
        },
        "commands": commands,
    }
