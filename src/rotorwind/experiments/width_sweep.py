"""Summary of a hidden-width sweep of the coefficient networks (issue 7, "Network width").

Paper claim: "the number of neurons for each hidden layer which satisfy [max error < 1 % of the
maximum value] is greater than 18".  The sweep is `scripts/train.py -m +experiment=width_sweep`
(conf/experiment/width_sweep.yaml): one job per width, the same data and training budget.  Each
job directory holds `train_summary.json` (written by `train()`: max |NN - analytic| in % of
max |analytic| per coefficient on the held-out test set + grid) and `.hydra/config.yaml` (the
width, `model.hidden`).  This module reads them, checks that every job used the same data and
budget, and writes `width_sweep.json`, `width_sweep.md` and `width_sweep.png`.

Several sweeps (e.g. two training budgets) can be summarised together: the first is the main
one, the others are tabulated beside it and drawn dashed; the verdict then says whether the
answer depends on the budget.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml
from tqdm import tqdm

from .. import config
from ..atomic import write_json, write_text
from ..errors import ConfigError, RotorwindError
from ..surrogate.data import NAMES

SUMMARY = "train_summary.json"
HELD_OUT = ("data_seed", "n_test", "grid_points")  # what makes the errors of two sweeps comparable


def _job_dirs(sweep_dir: Path) -> list[Path]:
    """Job directories of a sweep, also those of sweeps inside it (more widths at the same
    budget, e.g. `hydra.sweep.dir=<sweep>/narrow`), in job-number order."""

    def key(p: Path):
        rel = p.relative_to(sweep_dir).parts
        return tuple((0, int(x), "") if x.isdigit() else (1, 0, x) for x in rel)

    return sorted((p.parent for p in sweep_dir.glob(f"**/{SUMMARY}")), key=key)


def _is_train_job(cfg_file: Path) -> bool:
    try:
        cfg = yaml.safe_load(cfg_file.read_text())
    except (OSError, yaml.YAMLError):
        return False
    return isinstance(cfg, Mapping) and "model" in cfg


def job_width(job_dir: Path) -> tuple[list[int], int]:
    """(model.hidden, width) of a job from its `.hydra/config.yaml`; every hidden layer must
    have the same width (that is what the sweep varies)."""
    cfg_file = job_dir / ".hydra" / "config.yaml"
    if not cfg_file.is_file():
        raise RotorwindError(f"{job_dir}: no .hydra/config.yaml (not a Hydra job directory)")
    cfg = yaml.safe_load(cfg_file.read_text())
    hidden = (cfg.get("model") or {}).get("hidden") if isinstance(cfg, Mapping) else None
    if (
        not isinstance(hidden, list)
        or not hidden
        or any(isinstance(h, bool) or not isinstance(h, int) for h in hidden)
    ):
        raise RotorwindError(f"{cfg_file}: model.hidden is not a list of integers: {hidden!r}")
    if len(set(hidden)) != 1:
        raise RotorwindError(
            f"{cfg_file}: hidden layers of different widths {hidden}; a width sweep varies one "
            "width shared by every hidden layer"
        )
    return hidden, hidden[0]


def budget_of(summary: Mapping) -> dict:
    """What must be the same for every job: data (sizes, seed, held-out sets) and the epochs,
    batch size and loss of every phase."""
    t = summary["training"]
    return {
        "data_seed": t["data_seed"],
        "n_train": t["n_train"],
        "n_val": t["n_val"],
        "n_test": t["n_test"],
        "grid_points": t["grid_points"],
        "phases": {
            name: {k: p[k] for k in ("epochs", "batch_size", "loss_power")}
            for name, p in t["phases"].items()
        },
    }


def budget_label(budget: Mapping) -> str:
    """Short text of a training budget: epochs (and batch size) per optimiser phase."""
    phases = ", ".join(
        f"{name} {p['epochs']}" + (f" (batch {p['batch_size']})" if p["batch_size"] else "")
        for name, p in budget["phases"].items()
        if p["epochs"] > 0
    )
    return f"n_train {budget['n_train']}; epochs: {phases}"


def load_job(job_dir: Path) -> dict:
    """One training job's result: hidden widths and max held-out error per coefficient [% of max
    |value|]."""
    summary = json.loads((job_dir / SUMMARY).read_text())
    hidden, width = job_width(job_dir)
    coeffs = summary.get("coefficients") or {}
    missing = [n for n in NAMES if n not in coeffs]
    if missing:
        raise RotorwindError(f"{job_dir / SUMMARY}: no result for {missing}")
    return {
        "dir": str(job_dir),
        "hidden": hidden,
        "width": width,
        "seed": summary["training"]["seed"],
        "complete": bool(summary.get("complete", False)),
        "budget": budget_of(summary),
        "fit_time_s": summary["training"].get("fit_time_s"),
        "cpu_time_s": summary.get("cpu_time_s"),
        "max_err_pct": {n: float(coeffs[n]["max_err_pct"]) for n in NAMES},
        "zero_by_symmetry": {n: bool(coeffs[n]["zero_by_symmetry"]) for n in NAMES},
    }


def load_sweep(sweep_dir) -> tuple[list[dict], list[str]]:
    """The finished jobs of a sweep directory (and the directories of unfinished ones)."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise ConfigError("sweep_dir", f"no such directory: {sweep_dir}")
    dirs = _job_dirs(sweep_dir)
    if not dirs:
        raise RotorwindError(
            f"{sweep_dir}: no job with a {SUMMARY}; run "
            "`python scripts/train.py -m +experiment=width_sweep` first (or wait for it to finish)"
        )
    jobs, incomplete = [], []
    for d in tqdm(dirs, desc=f"jobs of {sweep_dir.name}", unit="job", disable=None):
        job = load_job(d)
        if job["complete"]:
            jobs.append(job)
        else:  # stopped early (stop_after_epochs) or interrupted: not the sweep's budget
            incomplete.append(str(d))
    if not jobs:
        raise RotorwindError(f"{sweep_dir}: no job has run all its phases ({incomplete})")
    # train jobs still running, failed or killed: a Hydra job directory with a model config
    # but without a summary (other Hydra runs inside the sweep directory are not jobs)
    incomplete += sorted(
        str(h.parent)
        for h in sweep_dir.glob("**/.hydra")
        if not (h.parent / SUMMARY).is_file() and _is_train_job(h / "config.yaml")
    )
    first = jobs[0]
    for job in jobs[1:]:
        if job["budget"] != first["budget"]:
            raise RotorwindError(
                f"{sweep_dir}: jobs with different data or training budgets: {first['dir']} "
                f"({first['budget']}) and {job['dir']} ({job['budget']}); a width sweep compares "
                "widths at one budget"
            )
    return jobs, incomplete


def smallest(widths: Sequence[int], ok: Sequence[bool]) -> int | None:
    """Smallest width that meets the target, or None."""
    return next((w for w, o in zip(widths, ok, strict=True) if o), None)


def smallest_from_here_on(widths: Sequence[int], ok: Sequence[bool]) -> int | None:
    """Smallest width from which every larger width of the sweep meets the target too."""
    out = None
    for w, o in zip(reversed(widths), reversed(ok), strict=True):
        if not o:
            break
        out = w
    return out


def verdict(widths: Sequence[int], smallest_all: int | None, claim_min_width: int) -> dict:
    """The paper's claim for one sweep: 'confirmed' when no width <= claim_min_width meets the
    target for all coefficients but a larger one does; 'refuted' when a width <= claim_min_width
    does; 'inconclusive' otherwise (nothing meets it, or no width on one side was tried)."""
    tried_small = any(w <= claim_min_width for w in widths)
    if smallest_all is None:
        return {"verdict": "inconclusive", "reason": "no width meets the target"}
    if smallest_all <= claim_min_width:
        return {
            "verdict": "refuted",
            "reason": f"width {smallest_all} <= {claim_min_width} meets the target",
        }
    if not tried_small:
        return {"verdict": "inconclusive", "reason": f"no width <= {claim_min_width} was tried"}
    return {
        "verdict": "confirmed",
        "reason": f"no width <= {claim_min_width} meets the target; {smallest_all} does",
    }


def summarize(jobs: Sequence[dict], target_pct: float, claim_min_width: int) -> dict:
    """Per width the worst job (over seeds, if several) per coefficient; the smallest widths
    that meet the target; the verdict on the claim."""
    widths = sorted({j["width"] for j in jobs})
    by_w = {w: [j for j in jobs if j["width"] == w] for w in widths}
    err = {n: [max(j["max_err_pct"][n] for j in by_w[w]) for w in widths] for n in NAMES}
    zero = [n for n in NAMES if all(j["zero_by_symmetry"][n] for j in jobs)]
    ok = {n: [e < target_pct for e in err[n]] for n in NAMES}
    all_ok = [all(ok[n][i] for n in NAMES) for i in range(len(widths))]
    fitted = [n for n in NAMES if n not in zero]
    worst = [max((err[n][i] for n in fitted), default=0.0) for i in range(len(widths))]
    worst_name = [
        max(fitted, key=lambda n, i=i: err[n][i]) if fitted else None for i in range(len(widths))
    ]
    s_all = smallest(widths, all_ok)
    seeds = sorted({j["seed"] for j in jobs})
    return {
        "budget": jobs[0]["budget"],
        "budget_label": budget_label(jobs[0]["budget"]),
        "label": f"{budget_label(jobs[0]['budget'])}; seed {', '.join(map(str, seeds))}",
        "widths": widths,
        "seeds": {str(w): sorted(j["seed"] for j in by_w[w]) for w in widths},
        "job_dirs": {str(w): [j["dir"] for j in by_w[w]] for w in widths},
        "fit_time_s": {str(w): max(j["fit_time_s"] or 0.0 for j in by_w[w]) for w in widths},
        "cpu_time_s": {str(w): max(j["cpu_time_s"] or 0.0 for j in by_w[w]) for w in widths},
        "zero_by_symmetry": zero,
        "max_err_pct": err,
        "worst_max_err_pct": worst,
        "worst_coefficient": worst_name,
        "all_meet_target": all_ok,
        "smallest_width_all": s_all,
        "smallest_width_all_from_here_on": smallest_from_here_on(widths, all_ok),
        "smallest_width_per_coefficient": {n: smallest(widths, ok[n]) for n in NAMES},
        "smallest_width_per_coefficient_from_here_on": {
            n: smallest_from_here_on(widths, ok[n]) for n in NAMES
        },
        "claim": verdict(widths, s_all, claim_min_width),
    }


def combined_verdict(sweeps: Sequence[dict]) -> str:
    """One sweep's verdict when all agree; else what differs between them."""
    verdicts = {s["claim"]["verdict"] for s in sweeps}
    if len(verdicts) == 1:
        return verdicts.pop()
    if all(s["budget"] == sweeps[0]["budget"] for s in sweeps):
        return "depends on the seed"
    return "depends on the budget"


def _fmt(x: float) -> str:
    if math.isinf(x):
        return "inf"
    return f"{x:.3f}" if x < 10 else f"{x:.1f}"


def markdown(result: Mapping) -> str:
    """Markdown table of a width-sweep result: max held-out error [% of max |value|] per width
    against the target."""
    t = result["target_pct"]
    lines = [
        f"# Hidden-width sweep: max held-out error [% of max |value|], target < {t:g} %",
        "",
        f"Claim (paper): the width meeting the target is > {result['claim_min_width']}. "
        f"Verdict: **{result['verdict']}**.",
    ]
    for s in result["sweeps"]:
        ws = s["widths"]
        lines += [
            "",
            f"## {s['label']}",
            "",
            f"Sweep `{s['sweep_dir']}`; verdict **{s['claim']['verdict']}** "
            f"({s['claim']['reason']}).",
            "",
            "| coefficient | "
            + " | ".join(str(w) for w in ws)
            + " | smallest width / from which all larger |",
            "|---" * (len(ws) + 2) + "|",
        ]
        for n in NAMES:
            first = s["smallest_width_per_coefficient"][n]
            stays = s["smallest_width_per_coefficient_from_here_on"][n]
            sw = f"{first or '-'} / {stays or '-'}"
            if n in s["zero_by_symmetry"]:
                cells = ["0" if e == 0 else _fmt(e) for e in s["max_err_pct"][n]]
                lines.append(f"| {n} (zero by symmetry) | " + " | ".join(cells) + f" | {sw} |")
                continue
            cells = [f"**{_fmt(e)}**" if e >= t else _fmt(e) for e in s["max_err_pct"][n]]
            lines.append(f"| {n} | " + " | ".join(cells) + f" | {sw} |")
        lines.append(
            "| worst | "
            + " | ".join(
                f"{_fmt(e)} ({c})"
                for e, c in zip(s["worst_max_err_pct"], s["worst_coefficient"], strict=True)
            )
            + f" | {s['smallest_width_all'] or '-'} / "
            + f"{s['smallest_width_all_from_here_on'] or '-'} |"
        )
        for key, what in (("fit_time_s", "fit wall time [s]"), ("cpu_time_s", "job CPU time [s]")):
            cells = " | ".join(f"{s[key][str(w)]:.0f}" for w in ws)
            lines.append(f"| {what} | {cells} | |")
        lines += [
            "",
            f"Smallest width meeting {t:g} % for all twelve coefficients: "
            f"{s['smallest_width_all'] or 'none'}; from which every larger width does too: "
            f"{s['smallest_width_all_from_here_on'] or 'none'}. Bold: misses the target.",
        ]
        if s["incomplete_jobs"]:
            lines.append(f"Not finished (left out): {', '.join(s['incomplete_jobs'])}.")
    return "\n".join(lines) + "\n"


def figure(result: Mapping, path: Path) -> Path:
    """Max error % vs width on a log scale: one colour per fitted coefficient, one line style
    per sweep (budget), the target drawn; the legends below the axes."""
    from ..flight.figures import plt, save_figure

    sweeps = result["sweeps"]
    fig, ax = plt.subplots(figsize=(9.0, 6.0 + 0.25 * len(sweeps)))
    styles = ["-", "--", ":", "-."]
    markers = ["o", "s", "^", "D"]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    zero = set().union(*(s["zero_by_symmetry"] for s in sweeps))
    fitted = [n for n in NAMES if n not in zero]
    coeff_handles, other_handles = [], []
    for k, s in enumerate(sweeps):
        for c, n in enumerate(fitted):
            (line,) = ax.semilogy(
                s["widths"],
                s["max_err_pct"][n],
                ls=styles[k % len(styles)],
                marker=markers[k % len(markers)],
                color=colors[c % len(colors)],
                label=n,
                ms=4,
            )
            if k == 0:
                coeff_handles.append(line)
        # the worst of the twelve (what the claim is about): thick, translucent
        (worst,) = ax.semilogy(
            s["widths"],
            s["worst_max_err_pct"],
            ls=styles[k % len(styles)],
            color="0.3",
            lw=5,
            alpha=0.3,
        )
        if k == 0:
            worst.set_label("worst coefficient (thick grey)")
            other_handles.append(worst)
        # one proxy line per sweep for the line-style legend
        (proxy,) = ax.plot(
            [], [], ls=styles[k % len(styles)], marker=markers[k % len(markers)], color="0.45"
        )
        proxy.set_label(s["label"])
        other_handles.append(proxy)
    t = result["target_pct"]
    other_handles.append(ax.axhline(t, color="k", lw=2.0, label=f"{t:g} % target (paper)"))
    cw = result["claim_min_width"]
    other_handles.append(
        ax.axvline(cw, color="grey", lw=0.8, ls=":", label=f"width {cw} (paper: needs more)")
    )
    ax.set_xlabel("tanh units per hidden layer (two hidden layers)")
    ax.set_ylabel("max |NN - analytic|, held-out test + grid [% of max |value|]")
    title = "Hidden-width sweep of the twelve coefficient networks"
    if zero:
        title += f"\n({', '.join(sorted(zero, key=NAMES.index))}: zero by symmetry, exactly 0)"
    ax.set_title(title, fontsize=10)
    ax.set_xticks(sorted({w for s in sweeps for w in s["widths"]}))
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    bottom = 0.135 + 0.032 * len(other_handles)
    fig.subplots_adjust(bottom=bottom)
    fig.legend(
        handles=coeff_handles,
        loc="lower center",
        ncol=len(coeff_handles),
        fontsize=8,
        bbox_to_anchor=(0.5, bottom - 0.12),
    )
    fig.legend(handles=other_handles, loc="lower center", ncol=1, fontsize=8, frameon=False)
    return save_figure(fig, path)


def run(cfg, out_dir=None) -> dict:
    """Summarise `cfg.sweep_dir` (and `cfg.compare_dirs`) into out_dir (default
    `cfg.out_dir`, else the sweep directory): width_sweep.{json,md,png}."""
    cfg = config.to_plain(cfg)
    sweep_dir = config.get(cfg, "sweep_dir")
    if not isinstance(sweep_dir, str) or not sweep_dir:
        raise ConfigError("sweep_dir", f"expected a directory, got {sweep_dir!r}")
    compare = cfg.get("compare_dirs") or []
    if not isinstance(compare, list) or not all(isinstance(d, str) for d in compare):
        raise ConfigError("compare_dirs", f"expected a list of directories, got {compare!r}")
    target = config.number(cfg, "target_pct", lo=0.0, strict_lo=True)
    claim_w = config.get(cfg, "claim_min_width")
    if isinstance(claim_w, bool) or not isinstance(claim_w, int) or claim_w < 1:
        raise ConfigError("claim_min_width", f"expected a positive integer, got {claim_w!r}")
    if out_dir is None:
        out_dir = cfg.get("out_dir") or sweep_dir
    out_dir = Path(out_dir)
    sweeps = []
    for i, d in enumerate([sweep_dir, *compare]):
        try:
            jobs, incomplete = load_sweep(d)
        except ConfigError as exc:
            key = "sweep_dir" if i == 0 else f"compare_dirs[{i - 1}]"
            raise ConfigError(key, str(exc).split(": ", 1)[-1]) from exc
        s = summarize(jobs, target, claim_w)
        sweeps.append({"sweep_dir": str(d), **s, "incomplete_jobs": incomplete})
    held_out = {k: sweeps[0]["budget"][k] for k in HELD_OUT}
    for s in sweeps[1:]:
        if {k: s["budget"][k] for k in HELD_OUT} != held_out:
            raise RotorwindError(
                f"{s['sweep_dir']} measured its errors on other held-out points than "
                f"{sweeps[0]['sweep_dir']} ({HELD_OUT} differ): not comparable"
            )
    result = {
        "claim": "the number of neurons per hidden layer meeting the target is greater than "
        f"{claim_w} (paper)",
        "target_pct": target,
        "claim_min_width": claim_w,
        "errors_measured_on": "held-out test set + grid of each box (train_summary.json)",
        "verdict": combined_verdict(sweeps),
        "sweeps": sweeps,
    }
    write_json(out_dir / "width_sweep.json", result)
    write_text(out_dir / "width_sweep.md", markdown(result))
    figure(result, out_dir / "width_sweep.png")
    return result
