"""The paper's figures as pass/fail checks on our results (bars from conf/paper/numbers.yaml)."""

from __future__ import annotations


def _check(name, value, bar, note=""):
    return {"name": name, "value": value, "bar": bar, "pass": bool(value <= bar), "note": note}


def paper_checks(cases: dict, paper: dict) -> list[dict]:
    out = []
    if "case1" in cases:
        c = cases["case1"]
        for est in ("vt", "ekf"):
            out.append(
                _check(
                    f"case1 {est} max |ug err| [m/s]",
                    c[est]["max_abs_err_mps"][0],
                    paper["case1"]["max_ug_err_mps"][est],
                )
            )
            out.append(
                _check(
                    f"case1 {est} max |vg err| [m/s]",
                    c[est]["max_abs_err_mps"][1],
                    paper["case1"]["max_vg_err_mps"][est],
                )
            )
    if "case2" in cases:
        c = cases["case2"]
        for est in ("vt", "ekf"):
            out.append(
                _check(
                    f"case2 {est} |<wg est> - <wg>| [m/s]",
                    abs(c[est]["mean_err_mps"][2]),
                    paper["case2"]["mean_wg_err_mps"][est],
                )
            )
    if "case3" in cases:
        c = cases["case3"]
        for est in ("vt", "ekf"):
            for i, comp in enumerate(("ug", "vg", "wg")):
                out.append(
                    _check(
                        f"case3 {est} |<{comp} est> - <{comp}>| [m/s]",
                        abs(c[est]["mean_err_mps"][i]),
                        paper["case3"]["mean_err_mps"][est],
                    )
                )
    if "case4" in cases:
        c = cases["case4"]
        for est in ("vt", "ekf"):
            for i, comp in enumerate(("ug", "vg", "wg")):
                out.append(
                    _check(
                        f"case4 {est} max {comp} err [% of peak]",
                        c[est]["max_err_pct_of_peak"][i],
                        paper["case4"]["max_err_pct_of_peak"][est],
                    )
                )
    return out
