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


def paper_table(case: dict, paper: dict, title: str) -> list[str]:
    lines = [
        f"### {title}",
        "",
        "| parameter | nominal | VT (paper) | KF (paper) | VT (ours) | EKF (ours) "
        "| truth (realised) |",
        "|---|---|---|---|---|---|---|",
    ]
    for label, kind, i in ROWS:
        key = f"{kind}_mps"
        lines.append(
            f"| {label} | {_f(paper['nominal'][kind][i])} | {_f(paper['vt'][kind][i])} | "
            f"{_f(paper['ekf'][kind][i])} | {_f(case['vt'][key][i])} | {_f(case['ekf'][key][i])} | "
            f"{_f(case['truth'][key][i])} |"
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
    lines = [
        "| case | flight [s] | simulate [s] | VT [s] | EKF [s] | EKF/VT | EKF refreshes |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, c in cases.items():
        vt, ekf = c["vt"]["wall_time_s"], c["ekf"]["wall_time_s"]
        lines.append(
            f"| {name} | {c['window_s'][1]:.0f} | {c['sim_wall_time_s']:.2f} | {vt:.3f} | "
            f"{ekf:.3f} | {ekf / vt:.1f} | {c['ekf']['diagnostics'].get('refreshes')} |"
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
    vt, ekf = c["vt"], c["ekf"]
    s = [
        f"**{name}.** Over t in {c['window_s']} s the VT's mean error is "
        f"({', '.join(_f(v) for v in vt['mean_err_mps'])}) m/s and its rmse "
        f"({', '.join(_f(v) for v in vt['rmse_mps'])}) m/s; the EKF's mean error is "
        f"({', '.join(_f(v) for v in ekf['mean_err_mps'])}) m/s, rmse "
        f"({', '.join(_f(v) for v in ekf['rmse_mps'])}) m/s.",
        _bound_sentence(c),
    ]
    if "w_overshoot_mps" in vt:
        s.append(
            f"Step response of w_g: VT overshoot {_f(vt['w_overshoot_mps'])} m/s, settling "
            f"{_f(vt['w_settle_time_s'], 2)} s; EKF overshoot {_f(ekf['w_overshoot_mps'])} m/s, "
            f"settling {_f(ekf['w_settle_time_s'], 2)} s (the paper: VT overshoots, KF "
            "approaches monotonically)."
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
        if v != primary and not any(results["variants"][v].get("sensors", {}).values())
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
