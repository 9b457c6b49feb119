"""Print the README's five-case tables from an evaluation's results.json.

    python scripts/readme_tables.py runs/evaluate/results.json

One markdown table per sensor variant: the paper's bars (bold where met), case-3 and case-5
rmse, the case-3 2-sigma coverage and the case-3 wall time, per estimator.
"""

from __future__ import annotations

import json
import sys

ESTIMATORS = ("vt", "ekf", "ekf_accel", "smoother")
TITLES = {"vt": "VT", "ekf": "EKF", "ekf_accel": "accel-EKF", "smoother": "smoother"}
BARS = (  # (row label, case, metric, components)
    ("case 1 max \\|u_g err\\| ≤ 0.09 / 0.11", "case1", "max_abs_err_mps", (0,)),
    ("case 1 max \\|v_g err\\| ≤ 0.005", "case1", "max_abs_err_mps", (1,)),
    ("case 2 \\|⟨ŵ_g⟩ − ⟨w_g⟩\\| ≤ 0.03", "case2", None, (2,)),
    ("case 3 \\|⟨ŵ⟩ − ⟨w⟩\\| (u, v, w) ≤ 0.04 / 0.06", "case3", None, (0, 1, 2)),
    ("case 4 max error, % of peak (u, v, w) ≤ 6 / 5", "case4", None, (0, 1, 2)),
)


def fmt(v: float) -> str:
    """Three decimals, two significant digits below 0.001."""
    return f"{v:.3f}" if abs(v) >= 1e-3 or v == 0 else f"{v:.2g}"


def bar_cell(checks, case, est, comps, metric):
    out = []
    for k in comps:
        hit = [
            c
            for c in checks
            if c.get("case") == case
            and c.get("estimator") == est
            and c.get("component") == k
            and (metric is None or c.get("metric") == metric)
        ]
        if not hit:
            return "–"
        c = hit[0]
        out.append(f"**{fmt(c['value'])}**" if c["pass"] else fmt(c["value"]))
    return ", ".join(out)


def table(res: dict, variant: str) -> str:
    cases = res["variants"][variant]["cases"]
    checks = res["checks"][variant]
    ests = [e for e in ESTIMATORS if e in cases["case3"]]
    lines = ["| bar (paper) | " + " | ".join(TITLES[e] for e in ests) + " |"]
    lines.append("|---" * (len(ests) + 1) + "|")
    for label, case, metric, comps in BARS:
        cells = [bar_cell(checks, case, e, comps, metric) for e in ests]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for case in ("case3", "case5"):
        cells = [", ".join(fmt(v) for v in cases[case][e]["rmse_mps"]) for e in ests]
        lines.append(f"| {case[:-1]} {case[-1]} rmse (u, v, w) [m/s] | " + " | ".join(cells) + " |")
    cov = []
    for e in ests:
        c = cases["case3"][e].get("coverage_2sigma")
        cov.append(", ".join(f"{v:.3f}" for v in c) if c else "–")
    lines.append("| case 3 2σ coverage (u, v, w) | " + " | ".join(cov) + " |")
    wall = [f"{cases['case3'][e]['wall_time_s']:.3f}" for e in ests]
    lines.append("| wall time, case 3 (50 s) [s] | " + " | ".join(wall) + " |")
    met = sum(c["pass"] for c in checks)
    return f"{variant}: {met} of {len(checks)} bars met\n\n" + "\n".join(lines)


def main(path: str) -> None:
    res = json.load(open(path))
    for variant in res["variants"]:
        print(table(res, variant), end="\n\n")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "runs/evaluate/results.json")
