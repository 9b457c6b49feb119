"""Monte Carlo over seeds with each case's flights flown in one batch (issue 14).

    python scripts/monte_carlo.py [n_seeds=20] [first_seed=0] hydra.run.dir=DIR

`scripts/evaluate.py -m +experiment=monte_carlo` runs one Hydra job per seed, and each job
flies its cases one by one.  Here every case, sensor-noise variant and seed of one flight
duration is flown in one batch by the batched simulator (`flight.batch_simulate.fly_batch`:
fly()'s flights, to round-off; a batch beats fly() from ~30 flights on), then
`evaluation.evaluate` runs seed by seed on those flights (`flight.run.preflown`) into
DIR/seed=K/, the layout of a multirun folder, and the sweep summary (`evaluation.aggregate`,
as the multirun's callback) into DIR/summary.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..config import number, to_plain
from ..errors import ConfigError
from ..flight.batch_simulate import CHUNK, fly_batch
from ..flight.run import Setup, preflown
from .evaluate import case_config, evaluate


def seeds_of(cfg: dict) -> list[int]:
    """first_seed, first_seed + 1, ... (n_seeds of them)."""
    n = int(number(cfg, "n_seeds", lo=1))
    first = int(number(cfg, "first_seed", lo=0))
    return list(range(first, first + n))


def _noise_variants(cfg: dict) -> list[dict]:
    """The distinct sensor configs of the variants (flights depend on the sensors only)."""
    out = {}
    for v in cfg.get("variants") or [{"name": "paper", "sensors": {}}]:
        sensors = {**cfg["sensors"], **(v.get("sensors") or {})}
        out.setdefault(json.dumps(sensors, sort_keys=True), sensors)
    return list(out.values())


def fly_seeds(cfg: dict, seeds: list[int]) -> list[tuple]:
    """(setup, flight) of every case, sensor variant and seed: the setups `evaluate` builds
    for the seed (`_Runs.flight`), flown in one batch per flight duration (the cases of one
    config share vehicle and simulator; the batch pays off with the number of flights in it,
    docs/profile.md)."""
    chunk = int(number(cfg, "sim_batch_chunk", lo=1)) if "sim_batch_chunk" in cfg else CHUNK
    groups = {}
    for name in cfg["cases"]:
        for sensors in _noise_variants(cfg):
            for seed in seeds:
                case = case_config(name, seed, cfg.get("duration_s"))
                setup = Setup.from_config({**cfg, "sensors": sensors, "case": case})
                groups.setdefault(setup.case.duration, []).append(setup)
    return [
        pair
        for setups in groups.values()
        for pair in zip(setups, fly_batch(setups, chunk), strict=True)
    ]


def run(cfg, out_dir: Path) -> dict:
    """Batched flights, one evaluation per seed into out_dir/seed=K, the summary into
    out_dir/summary; returns {"seeds", "sim_batch_s" [s], "evaluate_s" [s], "aggregate"}."""
    from .sweep_summary import summarise

    cfg = to_plain(cfg)
    if not cfg.get("cases"):
        raise ConfigError("cases", "give at least one case, e.g. cases=[case3]")
    seeds = seeds_of(cfg)
    out_dir = Path(out_dir)
    start = time.perf_counter()
    pairs = fly_seeds(cfg, seeds)
    sim_s = time.perf_counter() - start
    start = time.perf_counter()
    with preflown(pairs):
        for seed in seeds:
            evaluate({**cfg, "seed": seed}, out_dir / f"seed={seed}")
    eval_s = time.perf_counter() - start
    agg = summarise("monte_carlo", out_dir, out_dir / "summary", float(cfg.get("confidence", 0.95)))
    return {"seeds": seeds, "sim_batch_s": sim_s, "evaluate_s": eval_s, "aggregate": agg}
