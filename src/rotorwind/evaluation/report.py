"""report.md from results.json: every number in it is read from the results, none typed."""

from __future__ import annotations

from pathlib import Path

from ..atomic import write_text

ROWS = [
    ("<u>", "mean", 0),
    ("<v>", "mean", 1),
    ("<w>", "mean", 2),
    ("sigma_x", "std", 0),
    ("sigma_y", "std", 1),
    ("sigma_z", "std", 2),
]


def _f(v, nd=4):
    if v is None:
        return "n/a"
    return f"{v:.{nd}g}" if abs(v) < 1e-3 and v != 0 else f"{v:.{nd}f}"


LABELS = {"vt": "VT", "ekf": "EKF", "ekf_accel": "accel-EKF", "smoother": "smoother"}


def estimators(case: dict) -> list[str]:
    """The estimator entries of one case's results, in the order they were run."""
    return [k for k, v in case.items() if isinstance(v, dict) and "rmse_mps" in v]


def est_label(name: str) -> str:
    """The display name of an estimator."""
    return LABELS.get(name, name)


def paper_table(case: dict, paper: dict, title: str) -> list[str]:
    ests = estimators(case)
    lines = [
        f"### {title}",
        "",
        "| parameter | nominal | VT (paper) | KF (paper) | "
        + " | ".join(f"{est_label(e)} (ours)" for e in ests)
        + " | truth (realised) |",
        "|---|---|---|---|" + "---|" * len(ests) + "---|",
    ]
    for label, kind, i in ROWS:
        key = f"{kind}_mps"
        ours = " | ".join(_f(case[e][key][i]) for e in ests)
        lines.append(
            f"| {label} | {_f(paper['nominal'][kind][i])} | {_f(paper['vt'][kind][i])} | "
            f"{_f(paper['ekf'][kind][i])} | {ours} | {_f(case['truth'][key][i])} |"
        )
    return lines + [""]


def checks_table(checks: list[dict]) -> list[str]:
    lines = ["| check | ours | paper's bar | met |", "|---|---|---|---|"]
    for c in checks:
        lines.append(
            f"| {c['name']} | {_f(c['value'])} | {_f(c['bar'])} | "
            f"{'yes' if c['pass'] else '**no**'} |"
        )
    return lines + [""]


def timing_table(cases: dict) -> list[str]:
    first = next(iter(cases.values()))
    ests = estimators(first)
    lines = [
        "| case | flight [s] | simulate [s] | "
        + " | ".join(f"{est_label(e)} [s]" for e in ests)
        + " | EKF/VT | EKF refreshes |",
        "|---|---|---|" + "---|" * len(ests) + "---|---|",
    ]
    for name, c in cases.items():
        walls = " | ".join(f"{c[e]['wall_time_s']:.3f}" for e in ests)
        ratio = (
            f"{c['ekf']['wall_time_s'] / c['vt']['wall_time_s']:.1f}"
            if "vt" in c and "ekf" in c
            else "n/a"
        )
        refreshes = c["ekf"]["diagnostics"].get("refreshes") if "ekf" in c else None
        lines.append(
            f"| {name} | {c['window_s'][1]:.0f} | {c['sim_wall_time_s']:.2f} | {walls} | "
            f"{ratio} | {refreshes} |"
        )
    return lines + [""]


def _bound_sentence(c: dict) -> str:
    b = c["bound"]["mean_wind_std_mps"]
    return (
        f"With {c['bound']['accel_sigma_mps2']} m/s^2 accelerometer noise the Cramer-Rao bound "
        f"on the window-mean wind is ({_f(b[0])}, {_f(b[1])}, {_f(b[2])}) m/s."
    )


def _bar_mps(k: dict, c: dict) -> float:
    """The bar in m/s (a % of peak bar times the component's peak |true value|)."""
    if k.get("metric") != "max_err_pct_of_peak":
        return k["bar"]
    return k["bar"] * c[k["estimator"]]["peak_abs_true_mps"][k["component"]] / 100.0


def miss_reason(k: dict, c: dict, other: dict | None) -> str:
    """Why a bar is missed, from this run's numbers: the information bound where the
    estimator reads the accelerometer (the VT), and the same check without sensor noise."""
    out = []
    b = c.get("bound") or {}
    if "component" in k and k.get("estimator") == "vt" and b.get("accel_sigma_mps2", 0) > 0:
        i, bar = k["component"], _bar_mps(k, c)
        mean_b, per = b["mean_wind_std_mps"][i], b["per_sample_std_mps"][i]
        if bar < mean_b:
            out.append(
                f"The bar ({_f(bar)} m/s) is below the Cramer-Rao bound on the window mean "
                f"({_f(mean_b)} m/s): no unbiased estimator meets it with this noise."
            )
        elif k.get("metric") != "mean_err_mps":
            dt = (c["window_s"][1] - c["window_s"][0]) / max(1, b["samples"] - 1)
            need = dt * (per / bar) ** 2
            out.append(
                f"One sample carries a {_f(per)} m/s (1 sigma) wind uncertainty: an estimate "
                f"needs >= {_f(need, 3)} s of data (1 sigma, 3-4 sigma for a max over the "
                f"window) to stay under the bar ({_f(bar)} m/s), against a gust it must follow."
            )
    twin = (other or {}).get(k["name"])
    if twin is not None:
        verdict = "met" if twin["pass"] else "missed too"
        out.append(f"Without sensor noise: {_f(twin['value'])}, {verdict}.")
    return " ".join(out)


def case_paragraph(name: str, c: dict, checks: list[dict], other: dict | None = None) -> str:
    mine = [k for k in checks if k["name"].startswith(name + " ")]
    met = [k["name"] for k in mine if k["pass"]]
    missed = [k for k in mine if not k["pass"]]
    s = [f"**{name}.** Over t in {c['window_s']} s:"]
    for e in estimators(c):
        r = c[e]
        s.append(
            f"{est_label(e)} mean error ({', '.join(_f(v) for v in r['mean_err_mps'])}) m/s, rmse "
            f"({', '.join(_f(v) for v in r['rmse_mps'])}) m/s"
            + (
                f", 2-sigma coverage ({', '.join(_f(v, 3) for v in r['coverage_2sigma'])})"
                if "coverage_2sigma" in r
                else ""
            )
            + ";"
        )
    s.append(_bound_sentence(c))
    steps = [e for e in estimators(c) if "w_overshoot_mps" in c[e]]
    if steps:
        s.append(
            "Step response of w_g: "
            + "; ".join(
                f"{est_label(e)} overshoot {_f(c[e]['w_overshoot_mps'])} m/s, settling "
                f"{_f(c[e]['w_settle_time_s'], 2)} s"
                for e in steps
            )
            + " (the paper: VT overshoots, KF approaches monotonically)."
        )
    if mine:
        s.append(f"{len(met)} of {len(mine)} of the paper's bars met.")
    for k in missed:
        s.append(f"Missed: {k['name']} = {_f(k['value'])} against {_f(k['bar'])}.")
        reason = miss_reason(k, c, other)
        if reason:
            s.append(reason)
    return " ".join(s)


def write_report(results: dict, paper: dict, path: Path) -> Path:
    primary = results["primary_variant"]
    cases = results["cases"]
    checks = results["checks"][primary]
    lines = [
        "# rotorwind evaluation: the paper's five cases",
        "",
        f"Primary sensor variant: **{primary}**; coefficients: {results['coefficients']}; "
        f"seed override: {results['seed']}; total wall time {results['wall_time_s']:.1f} s. "
        "Every number below is read from results.json of this run.",
        "",
    ]
    for variant, v in results["variants"].items():  # the primary variant first
        tag = "" if variant == primary else f", {variant} sensors"
        vcases = v["cases"]
        if "case2" in vcases:
            lines += paper_table(vcases["case2"], paper["table2"], f"Table 2 (case 2{tag})")
        if "case3" in vcases:
            lines += paper_table(vcases["case3"], paper["table3"], f"Table 3 (case 3{tag})")
    lines += ["## The paper's bars", ""]
    for variant, vchecks in results["checks"].items():
        lines += [f"### sensors: {variant}", ""] + checks_table(vchecks)
    lines += ["## Timing", ""] + timing_table(cases)
    lines += ["## Case by case", ""]
    quiet = {  # the noise-free variant's checks, to tell noise from model error in a miss
        k["name"]: k
        for v, vchecks in results["checks"].items()
        if v != primary and results["variants"][v].get("noise_free")
        for k in vchecks
    }
    for name, c in cases.items():
        lines += [case_paragraph(name, c, checks, quiet), ""]
    for variant, v in results["variants"].items():
        if variant == primary:
            continue
        lines += [f"### With {variant} sensors", ""]
        for name, c in v["cases"].items():
            lines += [case_paragraph(name, c, results["checks"][variant]), ""]
    return write_text(path, "\n".join(lines) + "\n")
