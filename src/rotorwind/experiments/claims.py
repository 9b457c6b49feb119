"""Summaries of the sweeps that check the paper's secondary claims (one figure, one table)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import yaml

from ..atomic import write_json, write_text
from ..errors import ConfigError, RotorwindError
from ..flight.figures import plt, save_figure
from ..paths import CONF_DIR

CLAIMS = {"amax": "vt.a_max_mps2", "refresh": "ekf.refresh_threshold"}


def load_sweep(sweep_dir: Path, key: str) -> list[tuple[float, dict]]:
    """(swept value, results.json) per job, sorted by value; the value read from the job's
    recorded Hydra overrides, and the paper's numbers of the job's config (the shipped
    conf/paper/numbers.yaml when the job recorded none) added as results["paper"]."""
    runs = []
    for res in sorted(Path(sweep_dir).glob("*/results.json")):
        hydra_dir = res.parent / ".hydra"
        overrides = yaml.safe_load((hydra_dir / "overrides.yaml").read_text())
        values = [o.split("=", 1)[1] for o in overrides if o.split("=", 1)[0] == key]
        if values:
            results = json.loads(res.read_text())
            results.setdefault("paper", _job_paper_numbers(hydra_dir))
            runs.append((float(values[0]), results))
    if not runs:
        raise RotorwindError(f"no job of {sweep_dir} overrides {key}")
    return sorted(runs, key=lambda r: r[0])


def _job_paper_numbers(hydra_dir: Path) -> dict:
    config = hydra_dir / "config.yaml"
    job = yaml.safe_load(config.read_text()) if config.exists() else {}
    if isinstance(job, dict) and isinstance(job.get("paper"), dict):
        return job["paper"]
    return yaml.safe_load((CONF_DIR / "paper" / "numbers.yaml").read_text())


def convergence_bar(case: str, entry: dict, paper: dict) -> list[float] | None:
    """Per-component bar [m/s] on the final-window mean error inside which the EKF counts as
    converged: the paper's own EKF accuracy on that case (case 3: its mean-error bar, 0.06 m/s;
    case 4: 5 % of each component's peak |truth|); None for a case without a bar."""
    if case == "case3":
        return [float(paper["case3"]["mean_err_mps"]["ekf"])] * 3
    if case == "case4":
        pct = float(paper["case4"]["max_err_pct_of_peak"]["ekf"])
        return [pct / 100.0 * p for p in entry["peak_abs_true_mps"]]
    return None


def converged(case: str, entry: dict, paper: dict) -> bool | None:
    """The paper's "convergence of the procedure": the final-window mean error of every
    component within `convergence_bar` (and every rmse finite); None without a bar."""
    bar = convergence_bar(case, entry, paper)
    final = entry.get("final_mean_err_mps")
    if bar is None or final is None:
        return None
    finite = bool(np.all(np.isfinite(entry["rmse_mps"])) and np.all(np.isfinite(final)))
    return finite and all(abs(e) <= b for e, b in zip(final, bar, strict=True))


def amax_rows(runs) -> list[dict]:
    """One row per a_MAX value [m/s^2] of a sweep: case-1 settling [s] and overshoot [m/s], case-3
    errors [m/s]."""
    rows = []
    for value, res in runs:
        c1, c3 = res["cases"].get("case1"), res["cases"].get("case3")
        rows.append(
            {
                "a_max_mps2": value,
                "case1_settle_s": c1["vt"]["w_settle_time_s"] if c1 else None,
                "case1_overshoot_mps": c1["vt"]["w_overshoot_mps"] if c1 else None,
                "case3_max_abs_mean_err_mps": max(abs(e) for e in c3["vt"]["mean_err_mps"])
                if c3
                else None,
                "case3_std_est_mps": c3["vt"]["std_mps"] if c3 else None,
                "case3_std_true_mps": c3["truth"]["std_mps"] if c3 else None,
                "case3_rmse_mps": c3["vt"]["rmse_mps"] if c3 else None,
            }
        )
    return rows


def refresh_rows(runs) -> list[dict]:
    """One row per refresh threshold of a sweep: refreshes, EKF wall time [s] and rmse [m/s] of
    cases 3 and 4."""
    rows = []
    for value, res in runs:
        row = {"refresh_threshold": value}
        for name in ("case3", "case4"):
            c = res["cases"].get(name)
            if c is None:
                continue
            e = c["ekf"]
            row[name] = {
                "refreshes": e["diagnostics"].get("refreshes"),
                "wall_time_s": e["wall_time_s"],
                "rmse_mps": e["rmse_mps"],
                "max_abs_err_mps": e["max_abs_err_mps"],
                "final_mean_err_mps": e.get("final_mean_err_mps"),
                "final_window_s": e.get("final_window_s"),
                "converged_bar_mps": convergence_bar(name, e, res["paper"]),
                "converged": converged(name, e, res["paper"]),
            }
        rows.append(row)
    return rows


def _n(v, nd=3):
    if v is None:
        return "n/a"
    return f"{v:.{nd}f}"


def _vec(v, nd=3):
    return "n/a" if v is None else ", ".join(_n(x, nd) for x in v)


def amax_table(rows) -> str:
    """Markdown table of `amax_rows` (a_MAX [m/s^2], times [s], errors [m/s])."""
    lines = [
        "| a_MAX [m/s^2] | case-1 settling [s] | case-1 overshoot [m/s] | "
        "case-3 max \\|mean err\\| [m/s] | case-3 sigma est (u, v, w) [m/s] | "
        "case-3 sigma true [m/s] |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['a_max_mps2']:g} | {_n(r['case1_settle_s'], 2)} | "
            f"{_n(r['case1_overshoot_mps'])} | {_n(r['case3_max_abs_mean_err_mps'])} | "
            f"{_vec(r['case3_std_est_mps'])} | {_vec(r['case3_std_true_mps'])} |"
        )
    return "\n".join(lines) + "\n"


def _final_label(rows, case: str) -> str:
    """'last 5 s' from the jobs' own final window (results.json final_window_s)."""
    window = rows[0][case].get("final_window_s") if rows else None
    if not window:
        return "final window"
    return f"last {round(window[1] - window[0], 2):g} s"


def _yes_no(value) -> str:
    return "n/a" if value is None else ("yes" if value else "no")


def refresh_table(rows) -> str:
    """Markdown table of `refresh_rows` (threshold [%], wall time [s], rmse [m/s])."""
    cases = [c for c in ("case3", "case4") if rows and c in rows[0]]
    head = "| threshold [%] |" + "".join(
        f" {c} refreshes | {c} EKF wall [s] | {c} rmse (u, v, w) [m/s] | "
        f"{c} final error, {_final_label(rows, c)} (u, v, w) [m/s] | "
        f"{c} converged (final error within the paper's bar) |"
        for c in cases
    )
    lines = [head, "|---|" + "---|---|---|---|---|" * len(cases)]
    for r in rows:
        cells = "".join(
            f" {r[c]['refreshes']} | {_n(r[c]['wall_time_s'], 2)} | {_vec(r[c]['rmse_mps'])} | "
            f"{_vec(r[c].get('final_mean_err_mps'))} | {_yes_no(r[c]['converged'])} |"
            for c in cases
        )
        lines.append(f"| {100 * r['refresh_threshold']:g} |{cells}")
    bars = [
        f"{c}: {_vec(rows[0][c]['converged_bar_mps'])} m/s"
        for c in cases
        if rows[0][c].get("converged_bar_mps")
    ]
    if bars:
        lines += ["", "Convergence bars (the paper's EKF accuracy, u, v, w): " + "; ".join(bars)]
    return "\n".join(lines) + "\n"


def amax_figure(rows, path):
    """Figure of the a_MAX sweep (settling [s], overshoot and errors [m/s] against a_MAX [m/s^2])
    saved to path."""
    a = [r["a_max_mps2"] for r in rows]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    ax[0].semilogx(a, [r["case1_settle_s"] or np.nan for r in rows], "o-")
    ax[0].set_ylabel("case 1 VT settling time [s]")
    ax[1].semilogx(a, [r["case3_max_abs_mean_err_mps"] for r in rows], "o-")
    ax[1].set_ylabel("case 3 max |mean error| [m/s]")
    std = np.array([r["case3_std_est_mps"] for r in rows])
    for i, comp in enumerate(("ug", "vg", "wg")):
        ax[2].semilogx(a, std[:, i], "o-", label=f"est {comp}")
    ax[2].axhline(
        np.mean([r["case3_std_true_mps"] for r in rows]), color="k", ls=":", label="true (mean)"
    )
    ax[2].set_ylabel("case 3 sigma of the estimate [m/s]")
    ax[2].legend(fontsize=8)
    for x in ax:
        x.set_xlabel("a_MAX [m/s^2]")
        x.axvline(1.0, color="grey", lw=0.8)
        x.grid(alpha=0.3)
    fig.tight_layout()
    return save_figure(fig, path)


def refresh_figure(rows, path):
    """Figure of the refresh sweep (refreshes, wall time [s], rmse [m/s] against threshold [%])
    saved to path."""
    thr = [100 * r["refresh_threshold"] for r in rows]
    fig, ax = plt.subplots(1, 3, figsize=(14, 4))
    for name in ("case3", "case4"):
        if name not in rows[0]:
            continue
        ax[0].semilogx(thr, [r[name]["refreshes"] for r in rows], "o-", label=name)
        ax[1].semilogx(thr, [r[name]["wall_time_s"] for r in rows], "o-", label=name)
        ax[2].semilogx(thr, [max(r[name]["rmse_mps"]) for r in rows], "o-", label=name)
    for x, label in zip(ax, ("refreshes", "EKF wall time [s]", "worst rmse [m/s]"), strict=True):
        x.set_xlabel("refresh threshold [%]")
        x.set_ylabel(label)
        x.axvline(5.0, color="grey", lw=0.8)
        x.grid(alpha=0.3)
        x.legend(fontsize=8)
    fig.tight_layout()
    return save_figure(fig, path)


def run(cfg, out_dir: Path) -> list[dict]:
    """Summarise the sweep folder of claim cfg['claim'] (amax | refresh) into out_dir: JSON,
    markdown table, figure; returns the rows."""
    claim = str(cfg["claim"])
    if claim not in CLAIMS:
        raise ConfigError("claim", f"unknown claim {claim!r}; one of {list(CLAIMS)}")
    runs = load_sweep(Path(cfg["sweep_dir"]), CLAIMS[claim])
    rows = amax_rows(runs) if claim == "amax" else refresh_rows(runs)
    out_dir = Path(out_dir)
    (amax_figure if claim == "amax" else refresh_figure)(rows, out_dir / f"{claim}.png")
    write_json(out_dir / f"{claim}.json", rows)
    write_text(out_dir / f"{claim}.md", (amax_table if claim == "amax" else refresh_table)(rows))
    return rows
