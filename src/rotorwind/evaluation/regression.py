"""Regression values of the five cases: pick numbers out of an evaluation's results.json,
and compare a fresh run with the stored ones (tests/data/five_cases.json, read by
tests/test_regression_cases.py).

The stored file holds the overrides of the run it came from (the test replays them), the
metrics, their values per variant / case / estimator, and the tolerance |got - want| <=
abs + rel |want|.  `scripts/regression_values.py` regenerates it from a run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import yaml

from ..atomic import write_json
from ..config import number, to_plain
from ..errors import ConfigError, RotorwindError

FORMAT = "rotorwind.regression/1"


def run_overrides(results_path: Path) -> list[str]:
    """The command-line overrides of the run that wrote results_path (its .hydra folder),
    without the hydra.* ones (output folders)."""
    path = Path(results_path).parent / ".hydra" / "overrides.yaml"
    if not path.exists():
        raise RotorwindError(f"{path}: missing; regenerate from a scripts/evaluate.py run folder")
    return [o for o in yaml.safe_load(path.read_text()) or [] if not o.startswith("hydra.")]


def regression_values(results: dict, metrics) -> dict:
    """{variant: {case: {estimator: {metric: value}}}} of every variant, case and estimator
    entry of results.json that carries at least one of `metrics`."""
    out = {}
    for vname, variant in results["variants"].items():
        for cname, case in variant["cases"].items():
            for ename, entry in case.items():
                if not isinstance(entry, dict) or "rmse_mps" not in entry:
                    continue  # truth, window, bound ...: not an estimator
                picked = {m: entry[m] for m in metrics if m in entry}
                if picked:
                    out.setdefault(vname, {}).setdefault(cname, {})[ename] = picked
    return out


def mismatches(want: dict, got: dict, rel: float, abs_tol: float) -> list[str]:
    """One line per stored value that the fresh values miss (or lack)."""
    bad = []
    for path, w in _leaves(want):
        g = _lookup(got, path)
        where = "/".join(path)
        if g is _MISSING:
            bad.append(f"{where}: missing in the new run")
        elif not _close(w, g, rel, abs_tol):
            bad.append(f"{where}: stored {w}, got {g}")
    return bad


_MISSING = object()


def _leaves(tree, path=()):
    if isinstance(tree, dict):
        for k, v in tree.items():
            yield from _leaves(v, (*path, str(k)))
    else:
        yield path, tree


def _lookup(tree, path):
    for key in path:
        if not isinstance(tree, dict) or key not in tree:
            return _MISSING
        tree = tree[key]
    return tree


def _close(want, got, rel: float, abs_tol: float) -> bool:
    if want is None or got is None:
        return want is got  # e.g. a settling time that never settles
    if isinstance(want, list):
        return (
            isinstance(got, list)
            and len(want) == len(got)
            and all(_close(w, g, rel, abs_tol) for w, g in zip(want, got, strict=True))
        )
    if isinstance(want, bool) or isinstance(got, bool):
        return want == got
    return math.isclose(float(got), float(want), rel_tol=rel, abs_tol=abs_tol)


def write_values(cfg, out_dir=None) -> dict:
    """`scripts/regression_values.py`: results.json of a run -> the stored regression file."""
    cfg = to_plain(cfg)
    results_path = Path(cfg["results"])
    if not results_path.is_file():
        raise ConfigError("results", f"{results_path}: no such results.json")
    results = json.loads(results_path.read_text())
    metrics = list(cfg["metrics"])
    tol = cfg["tolerance"]
    stored = {
        "format": FORMAT,
        "source": (
            "python scripts/evaluate.py " + " ".join(run_overrides(results_path)) + "; "
            f"python scripts/regression_values.py results={results_path}"
        ),
        "overrides": run_overrides(results_path),
        "metrics": metrics,
        "tolerance": {
            "rel": number(tol, "rel", "tolerance.", lo=0.0),
            "abs": number(tol, "abs", "tolerance.", lo=0.0),
            "why": str(tol.get("why", "")),
        },
        "values": regression_values(results, metrics),
    }
    write_json(Path(cfg["out"]), stored)
    return stored
