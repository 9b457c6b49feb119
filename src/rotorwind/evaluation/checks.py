"""The paper's figures as pass/fail checks on our results (bars from conf/paper/numbers.yaml)."""

from __future__ import annotations

COMPONENTS = ("ug", "vg", "wg")


def _check(name, value, bar, note="", **where):
    """One bar; `where` (case, estimator, metric, component) lets the report explain a miss."""
    return {
        "name": name,
        "value": value,
        "bar": bar,
        "pass": bool(value <= bar),
        "note": note,
        **where,
    }


# (case, metric in results.json, components checked, paper bar key, label, absolute value?)
SPECS = (
    ("case1", "max_abs_err_mps", (0,), ("case1", "max_ug_err_mps"), "max |{c} err| [m/s]", False),
    ("case1", "max_abs_err_mps", (1,), ("case1", "max_vg_err_mps"), "max |{c} err| [m/s]", False),
    (
        "case2",
        "mean_err_mps",
        (2,),
        ("case2", "mean_wg_err_mps"),
        "|<{c} est> - <{c}>| [m/s]",
        True,
    ),
    (
        "case3",
        "mean_err_mps",
        (0, 1, 2),
        ("case3", "mean_err_mps"),
        "|<{c} est> - <{c}>| [m/s]",
        True,
    ),
    (
        "case4",
        "max_err_pct_of_peak",
        (0, 1, 2),
        ("case4", "max_err_pct_of_peak"),
        "max {c} err [% of peak]",
        False,
    ),
)


def paper_checks(cases: dict, paper: dict, bar_of: dict | None = None) -> list[dict]:
    """Every estimator in the results against the paper's bar of the estimator it stands in
    for (`bar_of`: e.g. the smoother is held to the VT's bars, ekf_accel to the KF's)."""
    bar_of = {"vt": "vt", "ekf": "ekf", **(bar_of or {})}
    out = []
    for case, metric, comps, (pcase, pkey), label, absolute in SPECS:
        if case not in cases:
            continue
        for est in [e for e in cases[case] if e in bar_of]:
            for i in comps:
                value = cases[case][est][metric][i]
                value = abs(value) if absolute else value
                name = f"{case} {est} " + label.format(c=COMPONENTS[i])
                bar = paper[pcase][pkey][bar_of[est]]
                out.append(
                    _check(name, value, bar, case=case, estimator=est, metric=metric, component=i)
                )
    return out
