"""Gather a Monte-Carlo sweep's results.json files into mean +- confidence intervals."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy import stats

from ..atomic import write_json, write_text
from ..errors import RotorwindError
from ..flight.figures import plt, save_figure
from .report import est_label, estimators

METRICS = ("mean_err_mps", "rmse_mps", "max_abs_err_mps", "std_mps")
COMPONENTS = ("ug", "vg", "wg")


def load_results(sweep_dir: Path) -> list[dict]:
    files = sorted(Path(sweep_dir).glob("*/results.json"))
    if not files:
        raise RotorwindError(f"no */results.json under {sweep_dir}: is it a multirun folder?")
    return [json.loads(f.read_text()) for f in files]


def interval(values, confidence: float) -> dict:
    v = np.asarray(values, dtype=float)
    mean = float(v.mean())
    if v.size < 2:
        return {"mean": mean, "half_width": None, "n": int(v.size)}
    half = float(stats.t.ppf(0.5 + confidence / 2, v.size - 1) * v.std(ddof=1) / np.sqrt(v.size))
    return {"mean": mean, "half_width": half, "n": int(v.size)}


def aggregate(results: list[dict], confidence: float = 0.95) -> dict:
    out = {"runs": len(results), "seeds": [r.get("seed") for r in results], "cases": {}}
    cases = sorted({c for r in results for c in r["cases"]})
    for case in cases:
        runs = [r["cases"][case] for r in results if case in r["cases"]]
        entry = {}
        for est in estimators(runs[0]):
            entry[est] = {
                m: {
                    comp: interval([run[est][m][i] for run in runs], confidence)
                    for i, comp in enumerate(COMPONENTS)
                }
                for m in METRICS
            }
            entry[est]["wall_time_s"] = interval(
                [run[est]["wall_time_s"] for run in runs], confidence
            )
            entry[est]["samples"] = {"mean_err_mps": [run[est]["mean_err_mps"] for run in runs]}
        out["cases"][case] = entry
    return out


def box_figure(agg: dict, path: Path) -> Path:
    cases = list(agg["cases"])
    fig, axes = plt.subplots(1, len(cases), figsize=(4.5 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases, strict=True):
        data, labels = [], []
        for est in agg["cases"][case]:
            errs = np.asarray(agg["cases"][case][est]["samples"]["mean_err_mps"])
            for i, comp in enumerate(COMPONENTS):
                data.append(errs[:, i])
                labels.append(f"{est_label(est)}\n{comp}")
        ax.boxplot(data, tick_labels=labels)
        ax.axhline(0, color="k", lw=0.8)
        ax.set_title(f"{case}: window-mean error, {agg['runs']} seeds")
        ax.set_ylabel("<w_est> - <w> [m/s]")
        ax.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def markdown(agg: dict, confidence: float) -> str:
    pct = int(round(100 * confidence))
    lines = [
        "| case | estimator | mean error ug | vg | wg | rmse ug | vg | wg |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for case, entry in agg["cases"].items():
        for est in entry:
            cells = []
            for m in ("mean_err_mps", "rmse_mps"):
                for comp in COMPONENTS:
                    iv = entry[est][m][comp]
                    hw = iv["half_width"]
                    cells.append(
                        f"{iv['mean']:+.4f} ± {hw:.4f}" if hw is not None else f"{iv['mean']:+.4f}"
                    )
            lines.append(f"| {case} | {est_label(est)} | " + " | ".join(cells) + " |")
    head = f"Monte Carlo over {agg['runs']} seeds: mean ± {pct} % interval (m/s).\n\n"
    return head + "\n".join(lines) + "\n"


def run(cfg, out_dir: Path) -> dict:
    confidence = float(cfg.get("confidence", 0.95))
    agg = aggregate(load_results(Path(cfg["sweep_dir"])), confidence)
    out_dir = Path(out_dir)
    write_json(out_dir / "aggregate.json", agg)
    box_figure(agg, out_dir / "aggregate.png")
    write_text(out_dir / "aggregate.md", markdown(agg, confidence))
    return agg
