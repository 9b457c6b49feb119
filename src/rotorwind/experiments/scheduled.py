"""`scripts/scheduled_ekf.py`: the refreshed and the scheduled EKF on the five cases.

The paper (after Fig. 8): scheduling H, F and K a priori with airspeed and altitude "would be
more efficient", but the scheduled filter "calculates velocities that do not always tend to the
real value of the wind velocity".  Each case is flown once per sensor variant of the evaluation
(conf/evaluate.yaml, read at run time) with the evaluation's own pieces (`case_config`, `fly`,
`score_case`, the per-case V of Eq. (33)); both filters run on the same log with the settings of
conf/estimator/ekf.yaml (the scheduled one composes it), so a tuning change there reaches both.

Speed: in-flight wall time of each filter; the scheduled filter's table (trims and Jacobians per
model, K per case) is a-priori work, reported apart.  Accuracy: rmse, max error and mean error
over the case's window, and the mean error over the final `final_window_s` of the flight:
"tends to the true wind" when every component of that mean is within `converged_tol_mps`.
A single script rather than an `evaluate.py -m estimator@ekf=ekf,ekf_scheduled` sweep: the two
filters must see the same log, and the comparison (differences, the verdict) needs both at once.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from ..atomic import write_json, write_text
from ..config import number, to_plain
from ..errors import ConfigError
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..evaluation.evaluate import case_config, estimator_config, score_case
from ..evaluation.metrics import final_window
from ..flight.figures import plt, save_figure
from ..flight.run import Setup, fly, versions
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams

FILTERS = (("ekf", "ekf"), ("ekf_scheduled", "scheduled"))  # result name, config key
COMPONENTS = ("u_g", "v_g", "w_g")


def _settings(cfg) -> dict:
    final = number(cfg, "final_window_s", lo=0.0, strict_lo=True)
    tol = number(cfg, "converged_tol_mps", lo=0.0, strict_lo=True)
    for key in ("ekf", "scheduled"):
        if not isinstance(cfg.get(key), dict):
            raise ConfigError(key, "missing: the estimator config of that filter")
    names = list(cfg.get("cases") or [])
    if not names:
        raise ConfigError("cases", "give at least one case, e.g. cases=[case3]")
    variants = list(cfg.get("variants") or [])
    if not variants:
        raise ConfigError("variants", "give at least one sensor variant")
    figure_variant = str(cfg.get("figure_variant", variants[0]["name"]))
    if figure_variant not in [v["name"] for v in variants]:
        known = [v["name"] for v in variants]
        raise ConfigError("figure_variant", f"unknown variant {figure_variant!r}; one of {known}")
    return {
        "final_window_s": final,
        "converged_tol_mps": tol,
        "cases": names,
        "variants": variants,
        "figure_variant": figure_variant,
    }


def _gain_work(diag: dict) -> dict:
    """What each filter spent on its gains in flight (and, scheduled, before it)."""
    if "table_lookups" in diag:
        return {
            "kind": "table",
            "table_lookups": diag["table_lookups"],
            "table_clamped": diag["table_clamped"],
            "riccati_solves_in_flight": 0,
            "table_time_s": diag["table_time_s"],
            "table_trim_build_s": diag["table_trim_build_s"],
            "trims_cached": diag["trims_cached"],
        }
    return {
        "kind": "refresh",
        "refreshes": diag["refreshes"],
        "riccati_solves_in_flight": diag.get("riccati_solves", 0),
        "gain_newton_steps": diag.get("gain_newton_steps", 0),
    }


def _warm_up(ekf_cfg, params, sensors, coefs):
    """One model call and one Jacobian before any timing: torch's first calls carry one-off
    set-up costs that would otherwise land on whichever filter runs first."""
    import torch

    flt = build_estimator(ekf_cfg, params, sensors, coefs)
    x = torch.zeros(12, dtype=torch.float64)
    x[0], x[11] = 30.0, -100.0
    u, w = coefs.controls_ref.clone(), torch.zeros(3, dtype=torch.float64)
    with torch.no_grad():
        flt.model.rhs(x.expand(8, 12), u.expand(8, 4), w.expand(8, 3))
    flt._jacobians(x, u, w)


def compare(cfg, out_dir: Path) -> dict:
    """Refreshed against scheduled EKF on the configured cases and sensor variants: errors [m/s],
    wall times [s], figures into out_dir."""
    cfg = to_plain(cfg)
    out_dir = Path(out_dir)
    st = _settings(cfg)
    for name in st["cases"]:  # fail on a bad case name before anything runs
        case_config(name, cfg.get("seed"), cfg.get("duration_s"))
    params = VehicleParams.from_config(cfg["vehicle"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    design_sensors = SensorNoise.from_config(cfg["sensors"])  # the filters' R
    turb_from_case = bool(cfg.get("ekf_turbulence_from_case", True))
    start = time.perf_counter()
    out = {
        "seed": cfg.get("seed"),
        "duration_s": cfg.get("duration_s"),
        "coefficients": cfg.get("coefficients", "networks"),
        "versions": versions(),
        "settings": {k: st[k] for k in ("final_window_s", "converged_tol_mps")},
        "config": {"ekf": cfg["ekf"], "ekf_scheduled": cfg["scheduled"]},
        "variants": {},
    }
    _warm_up(cfg["ekf"], params, design_sensors, coefs)
    series = {}
    with tqdm(
        total=len(st["cases"]) * len(st["variants"]), desc="scheduled_ekf", unit="case"
    ) as bar:
        for variant in st["variants"]:
            vname = variant["name"]
            sensors_cfg = {**cfg["sensors"], **(variant.get("sensors") or {})}
            cases = {}
            for name in st["cases"]:
                bar.set_postfix_str(f"{vname}:{name}")
                case = case_config(name, cfg.get("seed"), cfg.get("duration_s"))
                setup = Setup.from_config({**cfg, "sensors": sensors_cfg, "case": case})
                log = fly(setup, progress=False).log
                estimates = {}
                for label, key in FILTERS:
                    ec = estimator_config(
                        {**cfg, "ekf_turbulence_from_case": turb_from_case}, key, case, variant
                    )
                    estimator = build_estimator(ec, params, design_sensors, coefs)
                    (estimates[label],) = estimate(estimator, log)
                res = score_case(case, log, estimates)
                for label, _ in FILTERS:
                    e = estimates[label]
                    res[label].update(
                        final_window(
                            log.t,
                            e.wind,
                            log.wind_true,
                            st["final_window_s"],
                            st["converged_tol_mps"],
                        )
                    )
                    res[label]["gain_work"] = _gain_work(e.diagnostics)
                diff = estimates["ekf_scheduled"].wind - estimates["ekf"].wind
                res["scheduled_minus_refreshed_max_mps"] = np.abs(diff).max(0).tolist()
                res["speedup"] = res["ekf"]["wall_time_s"] / res["ekf_scheduled"]["wall_time_s"]
                cases[name] = res
                series[(vname, name)] = (
                    log.t,
                    log.wind_true,
                    {k: v.wind for k, v in estimates.items()},
                )
                bar.update(1)
            out["variants"][vname] = {"sensors": variant.get("sensors") or {}, "cases": cases}
    out["summary"] = {v: summary(out["variants"][v]["cases"]) for v in out["variants"]}
    out["wall_time_s"] = time.perf_counter() - start
    for v in out["variants"]:
        suffix = "" if v == st["figure_variant"] else f"_{v}"
        comparison_figure(series, v, st["cases"], out_dir / f"scheduled_ekf{suffix}.png")
    write_json(out_dir / "scheduled_ekf.json", out)
    write_text(out_dir / "scheduled_ekf.md", markdown(out))
    return out


def summary(cases: dict) -> dict:
    """Per variant: which filter tends to the true wind where, and the time ratios."""
    tends = {
        label: [n for n, c in cases.items() if c[label]["tends_to_truth"]] for label, _ in FILTERS
    }
    only_refreshed = [n for n in tends["ekf"] if n not in tends["ekf_scheduled"]]
    only_scheduled = [n for n in tends["ekf_scheduled"] if n not in tends["ekf"]]
    walls = {label: sum(c[label]["wall_time_s"] for c in cases.values()) for label, _ in FILTERS}
    return {
        "tends_to_truth": tends,
        "refreshed_only": only_refreshed,
        "scheduled_only": only_scheduled,
        "wall_time_s": walls,
        "speedup_total": walls["ekf"] / walls["ekf_scheduled"],
        "max_difference_mps": max(
            max(c["scheduled_minus_refreshed_max_mps"]) for c in cases.values()
        ),
    }


def _vec(v, fmt="{:.3f}"):
    return " / ".join(fmt.format(x) for x in v)


def markdown(out: dict) -> str:
    """Markdown tables of a `compare` result (errors [m/s], convergence and wall times [s])."""
    tol = out["settings"]["converged_tol_mps"]
    fw = out["settings"]["final_window_s"]
    lines = [
        "# Refreshed vs scheduled EKF",
        "",
        f"Components u_g / v_g / w_g [m/s]. *final* = mean error over the last {fw:g} s; "
        f"*tends* = every component of it within {tol:g} m/s. Wall = in-flight time of the "
        "filter call; the scheduled filter's a-priori table (trims + Jacobians once per model, "
        "K per case) is listed apart. Gain work: refreshes / Riccati solves (refreshed), table "
        "lookups / clamped (scheduled).",
        "",
    ]
    for vname, var in out["variants"].items():
        lines += [
            f"## Sensors: {vname}",
            "",
            "| case | filter | wall [s] | table [s] | gain work | rmse | max err | window mean err "
            "| final mean err | tends |",
            "|---|---|---:|---:|---|---|---|---|---|---|",
        ]
        for name, c in var["cases"].items():
            for label, _ in FILTERS:
                e = c[label]
                g = e["gain_work"]
                if g["kind"] == "table":
                    work = f"{g['table_lookups']} lookups / {g['table_clamped']} clamped"
                    table = f"{g['table_time_s']:.2f}"
                else:
                    work = f"{g['refreshes']} refreshes / {g['riccati_solves_in_flight']} Riccati"
                    table = "-"
                lines.append(
                    f"| {name} | {label} | {e['wall_time_s']:.2f} | {table} | {work} | "
                    f"{_vec(e['rmse_mps'])} | {_vec(e['max_abs_err_mps'])} | "
                    f"{_vec(e['mean_err_mps'])} | {_vec(e['final_mean_err_mps'])} | "
                    f"{'yes' if e['tends_to_truth'] else 'no'} |"
                )
        s = out["summary"][vname]
        lines += [
            "",
            f"- tends to the true wind: refreshed {s['tends_to_truth']['ekf'] or 'none'}, "
            f"scheduled {s['tends_to_truth']['ekf_scheduled'] or 'none'}",
            f"- only the refreshed tends: {s['refreshed_only'] or 'none'}; only the scheduled: "
            f"{s['scheduled_only'] or 'none'}",
            f"- total in-flight wall time: refreshed {s['wall_time_s']['ekf']:.2f} s, scheduled "
            f"{s['wall_time_s']['ekf_scheduled']:.2f} s (ratio {s['speedup_total']:.2f})",
            f"- largest |scheduled - refreshed| over all cases: {s['max_difference_mps']:.4f} m/s",
            "",
        ]
    lines.append(f"Total run time {out['wall_time_s']:.0f} s.")
    return "\n".join(lines) + "\n"


def comparison_figure(series: dict, variant: str, names, path: Path) -> Path:
    """Rows: cases; columns: u_g, v_g, w_g (truth dotted, refreshed dashed, scheduled solid)
    and |scheduled - refreshed| (log scale)."""
    fig, ax = plt.subplots(len(names), 4, figsize=(14, 2.1 * len(names) + 0.8), squeeze=False)
    for r, name in enumerate(names):
        t, truth, est = series[(variant, name)]
        for k in range(3):
            a = ax[r, k]
            a.plot(t, truth[:, k], ls=":", color="k", lw=1.5, label="true")
            a.plot(t, est["ekf"][:, k], ls="--", color="C3", lw=1.1, label="refreshed EKF")
            a.plot(t, est["ekf_scheduled"][:, k], color="C2", lw=1.0, label="scheduled EKF")
            a.set_ylabel(f"{name}\n{COMPONENTS[k]} [m/s]" if k == 0 else f"{COMPONENTS[k]} [m/s]")
            a.grid(alpha=0.3)
        diff = np.linalg.norm(est["ekf_scheduled"] - est["ekf"], axis=1)
        ax[r, 3].semilogy(t, np.maximum(diff, 1e-12), color="C1", lw=1.0)
        ax[r, 3].set_ylabel("|sched - refr| [m/s]")
        ax[r, 3].grid(alpha=0.3)
    ax[0, 0].legend(fontsize=7, loc="best")
    for a in ax[-1]:
        a.set_xlabel("t [s]")
    fig.suptitle(f"Refreshed vs scheduled EKF ({variant} sensors)")
    fig.tight_layout()
    return save_figure(fig, path)
