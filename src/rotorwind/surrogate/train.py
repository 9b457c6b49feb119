"""`train(cfg)`: data -> twelve networks -> held-out errors -> export (issue #3).

`scripts/train.py` is a thin Hydra wrapper around this function; tests call it with a composed
config.  Every config value is checked before any work starts (ConfigError names the key).
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Mapping
from pathlib import Path

import torch

from .. import config
from ..errors import CheckpointError, ConfigError
from ..paths import CHECKPOINT_DIR
from ..vehicle.params import VehicleParams
from .data import GROUP_NAMES, GROUP_SLICE, GROUPS, NAMES, DataSpec
from .export import export_networks, versions
from .module import Phase, SurrogateDataModule, SurrogateModule, log_figures
from .verify import coefficient_errors, json_safe, near_op_mask


def _int(cfg, key, prefix, lo, allow_none=False):
    v = config.get(cfg, key, prefix)
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"{prefix}{key}", f"expected an integer >= {lo}, got {v!r}")
    return v


def _bool(cfg, key, prefix=""):
    v = config.get(cfg, key, prefix)
    if not isinstance(v, bool):
        raise ConfigError(f"{prefix}{key}", f"expected true/false, got {v!r}")
    return v


def _partial(node, name):
    """Instantiate a `_partial_: true` config node into a callable (ConfigError on failure)."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    if not isinstance(node, Mapping) or "_target_" not in node:
        raise ConfigError(name, f"expected a mapping with _target_, got {node!r}")
    if node.get("_partial_") is not True:
        raise ConfigError(f"{name}._partial_", "must be true (the parameters are bound later)")
    try:
        return instantiate(node)
    except (InstantiationException, ImportError, AttributeError, TypeError) as exc:
        raise ConfigError(
            f"{name}._target_", f"cannot instantiate {node['_target_']!r}: {exc}"
        ) from exc


def parse_model(cfg) -> dict:
    hidden = config.get(cfg, "hidden", "model.")
    if (
        not isinstance(hidden, list | tuple)
        or not hidden
        or any(isinstance(h, bool) or not isinstance(h, int) or h < 1 for h in hidden)
    ):
        raise ConfigError("model.hidden", f"expected a list of positive integers, got {hidden!r}")
    return {"hidden": [int(h) for h in hidden]}


def parse_phases(cfg) -> tuple[list[Phase], int]:
    """optimizer group -> (phases, chunk_size)."""
    chunk = _int(cfg, "chunk_size", "optimizer.", 1)
    phases_cfg = config.get(cfg, "phases", "optimizer.")
    if not isinstance(phases_cfg, Mapping) or not phases_cfg:
        raise ConfigError("optimizer.phases", f"expected a non-empty mapping, got {phases_cfg!r}")
    phases = []
    for name, ph in phases_cfg.items():
        pre = f"optimizer.phases.{name}."
        if not isinstance(ph, Mapping):
            raise ConfigError(pre.rstrip("."), f"expected a mapping, got {ph!r}")
        epochs = _int(ph, "epochs", pre, 0)
        bs = _int(ph, "batch_size", pre, 1, allow_none=True)
        power = config.number(ph, "loss_power", pre, lo=1.0)
        make_opt = _partial(config.get(ph, "optimizer", pre), f"{pre}optimizer")
        sched = ph.get("scheduler")
        make_sched = None if sched is None else _partial(sched, f"{pre}scheduler")
        phases.append(Phase(str(name), epochs, power, bs, make_opt, make_sched))
    if sum(p.epochs for p in phases) == 0:
        raise ConfigError("optimizer.phases", "every phase has 0 epochs: nothing to train")
    return phases, chunk


def _check_trainer(cfg):
    if not isinstance(cfg, Mapping) or "_target_" not in cfg:
        raise ConfigError("trainer", f"expected a Trainer config with _target_, got {cfg!r}")
    _int(cfg, "check_val_every_n_epoch", "trainer.", 1)
    if cfg.get("max_epochs") is not None:
        raise ConfigError(
            "trainer.max_epochs",
            "is set from the optimizer phases; use stop_after_epochs to stop early",
        )


def _check_callbacks(cfg, val_every):
    cb = config.get(cfg, "callbacks")
    if not isinstance(cb, Mapping):
        raise ConfigError("callbacks", f"expected a mapping, got {cb!r}")
    ck = config.get(cb, "checkpoint", "callbacks.")
    every = _int(ck, "every_n_epochs", "callbacks.checkpoint.", 1)
    if every % val_every:
        raise ConfigError(
            "callbacks.checkpoint.every_n_epochs",
            f"must be a multiple of trainer.check_val_every_n_epoch ({val_every}), got {every}",
        )
    es = config.get(cb, "early_stopping", "callbacks.")
    if es is not None:
        _int(es, "patience", "callbacks.early_stopping.", 1)
    return cb


def _run_dir(cfg) -> Path:
    rd = cfg.get("run_dir")
    if rd is None:
        try:
            from hydra.core.hydra_config import HydraConfig

            rd = HydraConfig.get().runtime.output_dir
        except ValueError:  # not inside a Hydra app
            rd = Path.cwd()
    return Path(rd)


def _multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:
        return False


def find_last_checkpoint(run_dir: Path) -> Path:
    """last.ckpt of run_dir, else the newest last.ckpt of a sibling run (resume=true)."""
    own = run_dir / "checkpoints" / "last.ckpt"
    if own.is_file():
        return own
    candidates = sorted(
        run_dir.parent.glob("*/checkpoints/last.ckpt"), key=lambda p: p.stat().st_mtime
    )
    if not candidates:
        raise ConfigError(
            "resume",
            f"no last.ckpt in {own.parent} nor in any run under "
            f"{run_dir.parent}; pass ckpt_path=<file> or start afresh",
        )
    return candidates[-1]


def check_lightning_checkpoint(path: Path) -> None:
    """Refuse a resume checkpoint that the safe unpickler cannot read (code in a pickle, a
    corrupt file) before any work; Lightning then reads it with weights_only=True too."""
    import pickle

    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, OSError) as exc:
        raise CheckpointError(
            f"resume checkpoint {path} cannot be read safely (weights_only=True; pickled code "
            f"or a corrupt file is refused): {exc}"
        ) from exc
    if not isinstance(ck, dict) or "state_dict" not in ck or "epoch" not in ck:
        raise CheckpointError(f"resume checkpoint {path} is not a Lightning checkpoint")


def measure(net, data, target_pct: float) -> dict:
    """Max errors of the 12 networks on the held-out test set and grid (never trained on)."""
    out = {}
    with torch.no_grad():
        xs = torch.cat([data.splits["test"].x, data.splits["grid"].x], 1)
        y = torch.cat([data.splits["test"].y, data.splits["grid"].y], 1)
        y_nn = net(xs)
        for g in GROUPS:
            s = GROUP_SLICE[g]
            mask = near_op_mask(g, xs[s.start], data.op, data.spec.near_op).expand(6, -1)
            rows = coefficient_errors(
                GROUP_NAMES[g], y_nn[s], y[s], target_pct, data.spec.zero_tol, mask
            )
            out.update({r["name"]: {k: v for k, v in r.items() if k != "name"} for r in rows})
    return out


def train(cfg) -> dict:
    """Train the twelve networks from scratch (or resume) and export them.

    Returns a summary: wall times, epochs / optimiser steps / loss evaluations per phase, the
    held-out max errors per coefficient, whether all met the target, the export path.
    """
    t_start, cpu_start = time.perf_counter(), time.process_time()
    cfg = config.to_plain(cfg)
    # ---- validate everything first ---------------------------------------------------------
    P = VehicleParams.from_config(config.get(cfg, "vehicle"))
    spec = DataSpec.from_config(config.get(cfg, "data"))
    model_cfg = parse_model(config.get(cfg, "model"))
    phases, chunk = parse_phases(config.get(cfg, "optimizer"))
    trainer_cfg = config.get(cfg, "trainer")
    _check_trainer(trainer_cfg)
    val_every = trainer_cfg["check_val_every_n_epoch"]
    cb_cfg = _check_callbacks(cfg, val_every)
    seed = _int(cfg, "seed", "", 0)
    threads = _int(cfg, "threads", "", 1)
    target = config.number(cfg, "target_pct", lo=0.0, strict_lo=True)
    stop_after = _int(cfg, "stop_after_epochs", "", 1, allow_none=True)
    fig_every = _int(cfg, "figure_every_n_epochs", "", 0)
    do_export = _bool(cfg, "export")
    resume = _bool(cfg, "resume")
    ckpt_path = cfg.get("ckpt_path")
    if ckpt_path is not None and not isinstance(ckpt_path, str):
        raise ConfigError("ckpt_path", f"expected a path or 'last', got {ckpt_path!r}")
    if fig_every and fig_every % val_every:
        raise ConfigError(
            "figure_every_n_epochs",
            f"must be a multiple of trainer.check_val_every_n_epoch ({val_every})",
        )
    logger_cfg = cfg.get("logger")
    if logger_cfg is not None and (
        not isinstance(logger_cfg, Mapping) or "_target_" not in logger_cfg
    ):
        raise ConfigError(
            "logger", f"expected a logger config with _target_ or null, got {logger_cfg!r}"
        )
    run_dir = _run_dir(cfg)
    export_dir = cfg.get("export_dir")
    if export_dir is None:
        export_dir = run_dir / "export" if _multirun() else CHECKPOINT_DIR
    export_dir = Path(export_dir)
    if resume or ckpt_path == "last":
        ckpt = find_last_checkpoint(run_dir)
    elif ckpt_path is not None:
        ckpt = Path(ckpt_path)
        if not ckpt.is_file():
            raise ConfigError("ckpt_path", f"no checkpoint file at {ckpt}")
    else:
        ckpt = None
    if ckpt is not None:
        check_lightning_checkpoint(ckpt)

    # ---- build ---------------------------------------------------------------------------
    from hydra.utils import instantiate
    from lightning.pytorch.loggers import TensorBoardLogger

    warnings.filterwarnings("ignore", message=".*does not have many workers.*")
    warnings.filterwarnings("ignore", message=".*smaller than the logging interval.*")
    torch.set_num_threads(threads)
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    dm = SurrogateDataModule(P, spec)
    dm.setup()
    data = dm.data
    t_data = time.perf_counter() - t0

    module = SurrogateModule(
        NAMES, data.active.tolist(), model_cfg["hidden"], phases, seed, chunk, fig_every
    )
    module.net.set_normalization(data.in_lo, data.in_hi, data.out_mean, data.out_std)
    max_epochs = module.total_epochs if stop_after is None else min(stop_after, module.total_epochs)
    callbacks = [instantiate(cb_cfg["checkpoint"], dirpath=str(run_dir / "checkpoints"))]
    if cb_cfg.get("early_stopping") is not None:
        callbacks.append(instantiate(cb_cfg["early_stopping"]))
    logger = False if logger_cfg is None else instantiate(logger_cfg, save_dir=str(run_dir))
    trainer = instantiate(
        trainer_cfg,
        max_epochs=max_epochs,
        callbacks=callbacks,
        logger=logger,
        default_root_dir=str(run_dir),
    )

    t0 = time.perf_counter()
    trainer.fit(
        module,
        datamodule=dm,
        ckpt_path=str(ckpt) if ckpt else None,
        weights_only=True if ckpt else None,
    )
    t_fit = time.perf_counter() - t0

    # ---- measure, log, export ------------------------------------------------------------
    epochs_done = int(trainer.current_epoch)
    complete = epochs_done >= module.total_epochs or trainer.should_stop
    early = bool(trainer.should_stop) and epochs_done < module.total_epochs
    net = module.best_network()
    metrics = measure(net, data, target)
    passed = all(m["passed"] for m in metrics.values())
    start = 0
    per_phase = {}
    for p in module.phases:
        end = start + p.epochs
        done = max(0, min(epochs_done, end) - start)
        steps_per_epoch = 1 if p.batch_size is None else math.ceil(spec.n_train / p.batch_size)
        per_phase[p.name] = {
            **p.describe(),
            "epochs_run": done,
            "optimizer_steps": done * steps_per_epoch,
            "loss_evaluations_this_process": module.evals.get(p.name, 0),
        }
        start = end
    if logger:
        log_figures(logger, data, net, step=epochs_done)
        hp = {
            "seed": seed,
            "hidden": str(model_cfg["hidden"]),
            "n_train": spec.n_train,
            "gamma_box": str(list(spec.box["gamma"])),
            **{f"{p.name}/epochs": p.epochs for p in phases},
            **{f"{p.name}/loss_power": p.loss_power for p in phases},
        }
        worst = max(
            (m["max_err_pct"] for m in metrics.values() if not m["zero_by_symmetry"]), default=0.0
        )
        hp_metrics = {"hp/test_max_err_pct": worst, "hp/fit_time_s": t_fit}
        if isinstance(logger, TensorBoardLogger):  # hparams linked to metrics in the HPARAMS tab
            logger.log_hyperparams(hp, hp_metrics)
        else:
            logger.log_hyperparams(hp)
            logger.log_metrics(hp_metrics, step=epochs_done)
        logger.finalize("success")
    training = {
        "seed": seed,
        "data_seed": spec.seed,
        "n_train": spec.n_train,
        "n_val": spec.n_val,
        "n_test": spec.n_test,
        "grid_points": spec.grid_points,
        "phases": per_phase,
        "epochs": epochs_done,
        "early_stopped": early,
        "resumed_from": str(ckpt) if ckpt else None,
        "fit_time_s": t_fit,
        "data_time_s": t_data,
        "threads": threads,
        "selection": "per network, the parameters with the lowest validation max error",
        "errors_measured_on": "held-out test set and grid (never used for training/selection)",
    }
    exported = None
    if do_export and complete:
        exported = str(export_networks(net, data, export_dir, metrics, training, P))
    summary = {
        "run_dir": str(run_dir),
        "wall_time_s": time.perf_counter() - t_start,
        # CPU seconds of this process, all threads: ~threads x wall time on an idle machine;
        # a wall time much above cpu_time_s / threads means other processes took the cores
        "cpu_time_s": time.process_time() - cpu_start,
        "complete": bool(complete),
        "passed": bool(passed),
        "target_pct": target,
        "coefficients": metrics,
        "training": training,
        "exported": exported,
        "tensorboard": str(run_dir / "tb") if logger else None,
        "versions": versions(),
    }
    (run_dir / "train_summary.json").write_text(json.dumps(json_safe(summary), indent=1) + "\n")
    return summary
