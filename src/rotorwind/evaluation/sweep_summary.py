"""A Hydra callback that summarises a sweep when its last job ends, so that one command
(`scripts/evaluate.py -m +experiment=...`) runs the sweep and writes its figure and table.

The experiment configs register it under `hydra.callbacks`; `scripts/claims.py` and
`scripts/aggregate.py` do the same summary for an existing sweep folder.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from ..errors import ConfigError

log = logging.getLogger(__name__)
KINDS = ("amax", "refresh", "monte_carlo", "width")


def summarise(kind: str, sweep_dir: Path, out_dir: Path, confidence: float = 0.95, **width):
    """The summary of one sweep folder into out_dir (the figure, JSON and markdown table).
    `width`: target_pct and claim_min_width of the network-width summary."""
    if kind == "width":
        from ..experiments.width_sweep import run as width_summary

        return width_summary({"sweep_dir": str(sweep_dir), "compare_dirs": [], **width}, out_dir)
    if kind == "monte_carlo":
        from .aggregate import run as aggregate

        return aggregate({"sweep_dir": str(sweep_dir), "confidence": confidence}, out_dir)
    if kind in ("amax", "refresh"):
        from ..experiments.claims import run as claim

        return claim({"claim": kind, "sweep_dir": str(sweep_dir)}, out_dir)
    raise ConfigError("hydra.callbacks.sweep_summary.kind", f"unknown {kind!r}; one of {KINDS}")


class SweepSummary(Callback):
    """On multirun end: `summarise` the sweep into <sweep dir>/summary."""

    def __init__(self, kind: str, confidence: float = 0.95, **width) -> None:
        if kind not in KINDS:
            raise ConfigError(
                "hydra.callbacks.sweep_summary.kind", f"unknown {kind!r}; one of {KINDS}"
            )
        self.kind, self.confidence, self.width = kind, float(confidence), width

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        sweep_dir = Path(str(config.hydra.sweep.dir))
        out = sweep_dir / "summary"
        summarise(self.kind, sweep_dir, out, self.confidence, **self.width)
        log.info("sweep summary (%s) -> %s", self.kind, out)
