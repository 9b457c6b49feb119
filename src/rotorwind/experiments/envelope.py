"""The envelope evaluation (issue 11 item 4): the estimators on flights they were never tuned on.

Level flight across the speed range in the case-3 wind, the manoeuvres of conf/case/ (plans),
steady head-, tail- and crosswinds, and a 1-cosine gust family, each flown once per sensor
variant and estimated by every estimator of the evaluation.  The flights and the goals are fixed
in conf/envelope.yaml before the run; every number in envelope.json comes from this run.
"""

from __future__ import annotations

import copy
import time
from pathlib import Path

import numpy as np
import torch
from joblib import Parallel, delayed
from tqdm.auto import tqdm

from ..atomic import write_json, write_text
from ..config import to_plain
from ..errors import ConfigError
from ..evaluation.evaluate import (
    case_config,
    case_figure,
    estimator_config,
    noise_free,
    score_case,
)
from ..flight.cases import fit_to_duration
from ..flight.figures import plt, save_figure
from ..flight.run import Setup, fly, versions
from ..flight.sensors import SensorNoise
from ..vehicle.dynamics import attitude_trig, rotation_body_to_ned, wind_in_body
from ..vehicle.params import VehicleParams

COMPONENTS = ("ug", "vg", "wg")


def _flight(base: dict, name: str, seed: int, description: str, **changes) -> dict:
    case = copy.deepcopy(base)
    case.update(name=name, seed=int(seed), description=description, **changes)
    case["window_s"] = [case["window_s"][0], None]  # to the end of the (new) duration
    return case


def flights(cfg: dict) -> dict:
    """name -> (kind, case dict, reference level flight or None), built from the config."""
    out = {}
    lv = cfg["level"]
    base = case_config(lv["base"], None, None)
    for i, v in enumerate(lv["speeds_mps"]):
        name = f"level_{v:g}"
        case = _flight(base, name, lv["seed"] + i, f"level {v:g} m/s in the case-3 wind")
        case.update(speed_mps=float(v), duration_s=float(lv["duration_s"]))
        out[name] = ("level", case, None)
    for name, ref in (cfg.get("manoeuvres") or {}).items():
        ref_name = f"level_{float(ref):g}"
        if ref_name not in out:
            raise ConfigError(f"manoeuvres.{name}", f"no level flight at {ref} m/s to compare to")
        out[name] = ("manoeuvre", case_config(name, None, None), ref_name)
    sw = cfg["steady_winds"]
    base = case_config(sw["base"], None, None)
    for i, wind in enumerate(sw["winds_mps"]):
        name = wind_name(wind)
        case = _flight(base, name, sw["seed"] + i, f"{name} {list(wind)} m/s + case-3 turbulence")
        case["duration_s"] = float(sw["duration_s"])
        case["wind"] = {**case["wind"], "mean_mps": [float(w) for w in wind]}
        out[name] = ("steady_wind", case, None)
    g = cfg["gusts"]
    i = 0
    for axis, amp in g["amplitudes_mps"].items():
        for length in g["lengths_m"]:
            name = f"gust_{axis}_{length:g}m"
            gust = {"t0_s": g["t0_s"], "length_m": float(length), "amplitude_mps": list(amp)}
            case = {
                "name": name,
                "description": f"1-cosine {axis} gust {list(amp)} m/s over {length:g} m",
                "duration_s": float(g["duration_s"]),
                "speed_mps": float(g["speed_mps"]),
                "altitude_m": float(g["altitude_m"]),
                "seed": int(g["seed"]) + i,
                "window_s": [0.0, None],
                "wind": {"one_minus_cosine": gust},
            }
            out[name] = ("gust", case, None)
            i += 1
    return {n: (kind, fit_to_duration(case), ref) for n, (kind, case, ref) in out.items()}


def wind_name(wind) -> str:
    """headwind_5, tailwind_2.5, crosswind_5...: what a vehicle flying north feels."""
    u, v, w = (float(c) for c in wind)
    if v == 0 and w == 0:
        kind = "headwind" if u < 0 else "tailwind"
    else:
        kind = "crosswind" if w == 0 and u == 0 else "wind"
    return f"{kind}_{float(np.linalg.norm([u, v, w])):g}"


def airspeed(log) -> np.ndarray:
    """(N,) true airspeed [m/s] from the true state and wind of a simulated log."""
    x, w = torch.as_tensor(log.state_true), torch.as_tensor(log.wind_true)
    R = rotation_body_to_ned(attitude_trig(x[:, 3], x[:, 4], x[:, 5]))
    wb = wind_in_body(R, w[:, 0], w[:, 1], w[:, 2])
    return torch.sqrt(sum((x[:, i] - wb[i]) ** 2 for i in range(3))).numpy()


def gust_recovery(log, est_wind, case) -> dict:
    """Peak of the estimate over the peak of the truth on the gust's main axis."""
    amp = np.asarray(case["wind"]["one_minus_cosine"]["amplitude_mps"], dtype=float)
    i = int(np.argmax(np.abs(amp)))
    sign = np.sign(amp[i])
    return {
        "gust_axis": COMPONENTS[i],
        "peak_ratio": float((sign * est_wind[:, i]).max() / (sign * log.wind_true[:, i]).max()),
    }


def run_flight(cfg: dict, name: str, kind: str, case: dict, out_dir: Path) -> dict:
    """One flight per variant, every estimator on it, scored (a joblib job)."""
    from ..estimation.factory import build_estimator, coefficient_set, estimate
    from ..estimation.fit_check import model_fit
    from ..tasks.common import setup_torch

    setup_torch()
    params = VehicleParams.from_config(cfg["vehicle"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    design = SensorNoise.from_config(cfg["sensors"])
    out = {"kind": kind, "description": case.get("description", ""), "variants": {}}
    if kind == "gust":
        out["length_m"] = float(case["wind"]["one_minus_cosine"]["length_m"])
    for variant in cfg["variants"]:
        sensors_cfg = {**cfg["sensors"], **(variant.get("sensors") or {})}
        start = time.perf_counter()
        log = fly(Setup.from_config({**cfg, "sensors": sensors_cfg, "case": case}), False).log
        sim_wall = time.perf_counter() - start
        estimates, est_objects = {}, {}
        for est in cfg["estimators"]:
            est_objects[est] = build_estimator(
                estimator_config(cfg, est, case, variant), params, design, coefs
            )
            (estimates[est],) = estimate(est_objects[est], log)
        res = score_case(case, log, estimates, float(cfg.get("final_window_s", 5.0)))
        mask = log.t >= res["window_s"][0] - 1e-9
        res["airspeed_mps"] = float(airspeed(log)[mask].mean())
        res["sim_wall_time_s"] = sim_wall
        if "plan" in case:
            res["plan"] = case["plan"]
        if kind == "gust":
            for est, e in estimates.items():
                res[est].update(gust_recovery(log, e.wind, case))
        for est in cfg.get("fit_check_estimators") or []:  # every flight here is a correct model
            fit = model_fit(est_objects[est], log, estimates[est], design, cfg.get("fit_check"))
            if fit is not None:
                res[est]["model_fit"] = {
                    k: fit[k] for k in ("alarm", "max_abs_z", "z_threshold", "message")
                }
        for est in estimates:  # the per-sample diagnostics are in the estimate files, not here
            res[est].pop("diagnostics", None)
        out["variants"][variant["name"]] = res
        if kind != "level" or variant.get("primary"):
            case_figure(name, case, log, estimates, variant, out_dir / "flights")
    return out


def checks(results: dict, cfg: dict) -> list[dict]:
    """The goals on this run (conf/envelope.yaml `bars`): level window-mean errors, manoeuvre
    rmse ratios, gust peaks, and no bias alarm on these correct-model flights."""
    out = []
    for name, r in results.items():
        for vname in r["variants"]:
            for est in cfg["estimators"]:
                out += _flight_checks(name, r, vname, est, results, cfg)
    return out


def _flight_checks(name, r, vname, est, results, cfg) -> list[dict]:
    bars, e, out = cfg["bars"], r["variants"][vname][est], []
    if r["kind"] == "level":
        bar = (
            bars["level_mean_err_noise_free_mps"]
            if is_noise_free(cfg, vname)
            else bars["level_mean_err_mps"].get(est)
        )
        if bar is not None:
            value = float(np.abs(e["mean_err_mps"]).max())
            out.append(_check(name, vname, est, "max |mean err| [m/s]", value, bar))
    elif r["kind"] == "manoeuvre":
        ref = results[r["reference"]]["variants"][vname][est]["rmse_mps"]
        ratio = float(max(a / b for a, b in zip(e["rmse_mps"], ref, strict=True)))
        label = f"rmse / {r['reference']} rmse (worst axis)"
        out.append(_check(name, vname, est, label, ratio, bars["manoeuvre_rmse_ratio"]))
    elif r["kind"] == "gust" and est in bars["gust_estimators"]:
        if r["length_m"] >= bars["gust_min_length_m"]:
            value = abs(e["peak_ratio"] - 1.0)
            label = "|peak ratio - 1|"
            out.append(_check(name, vname, est, label, value, bars["gust_peak_tolerance"]))
    if "model_fit" in e:  # a correct vehicle: an alarm is a false alarm
        value = float(e["model_fit"]["alarm"])
        out.append(_check(name, vname, est, "bias alarm fired", value, 0.0))
    return out


def is_noise_free(cfg: dict, variant: str) -> bool:
    """True when every sensor sigma of the variant's sensors is zero."""
    v = next(v for v in cfg["variants"] if v["name"] == variant)
    return noise_free({**cfg["sensors"], **(v.get("sensors") or {})})


def _check(flight, variant, est, metric, value, bar):
    return {
        "flight": flight,
        "variant": variant,
        "estimator": est,
        "metric": metric,
        "value": value,
        "bar": bar,
        "pass": bool(value <= bar),
    }


def _fmt3(v):
    return "(" + ", ".join(f"{x:+.3f}" for x in v) + ")"


def markdown(results: dict, chk: list[dict], cfg: dict) -> str:
    """Summary tables: every flight's mean error and rmse per estimator and variant, the goals."""
    lines = ["# Envelope evaluation", ""]
    for variant in cfg["variants"]:
        vname = variant["name"]
        lines += [
            f"## {vname} sensors",
            "",
            "| flight | airspeed [m/s] | estimator | mean err (u, v, w) [m/s] | rmse (u, v, w) "
            "[m/s] | extra |",
            "|---|---|---|---|---|---|",
        ]
        for name, r in results.items():
            v = r["variants"][vname]
            for est in cfg["estimators"]:
                e = v[est]
                extra = []
                if "peak_ratio" in e:
                    extra.append(f"peak ratio {e['peak_ratio']:.3f} ({e['gust_axis']})")
                if "coverage_2sigma" in e:
                    extra.append(
                        "2σ coverage " + ", ".join(f"{c:.2f}" for c in e["coverage_2sigma"])
                    )
                lines.append(
                    f"| {name} | {v['airspeed_mps']:.1f} | {est} | {_fmt3(e['mean_err_mps'])} | "
                    f"{_fmt3(e['rmse_mps'])} | {'; '.join(extra)} |"
                )
        lines.append("")
    met = sum(c["pass"] for c in chk)
    lines += [
        f"## Goals: {met} of {len(chk)} met",
        "",
        "| flight | sensors | estimator | metric | value | bar | met |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in chk:
        lines.append(
            f"| {c['flight']} | {c['variant']} | {c['estimator']} | {c['metric']} | "
            f"{c['value']:.4f} | {c['bar']:g} | {'yes' if c['pass'] else '**no**'} |"
        )
    return "\n".join(lines) + "\n"


def figure(results: dict, cfg: dict, path: Path) -> Path:
    """Window-mean error and rmse against airspeed: level flights as lines, others as points."""
    variants = [v["name"] for v in cfg["variants"]]
    fig, axes = plt.subplots(
        2 * len(variants), 3, figsize=(13, 3.2 * 2 * len(variants)), sharex=True, squeeze=False
    )
    palette = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    colours = {est: palette[i % len(palette)] for i, est in enumerate(cfg["estimators"])}
    level = [n for n, r in results.items() if r["kind"] == "level"]
    other = [n for n, r in results.items() if r["kind"] != "level"]
    for row, vname in enumerate(variants):
        for j, (metric, label) in enumerate((("mean_err_mps", "mean error"), ("rmse_mps", "rmse"))):
            for i, comp in enumerate(COMPONENTS):
                ax = axes[2 * row + j, i]
                for est in cfg["estimators"]:
                    V = [results[n]["variants"][vname]["airspeed_mps"] for n in level]
                    y = [results[n]["variants"][vname][est][metric][i] for n in level]
                    ax.plot(V, y, "o-", color=colours[est], lw=1.2, ms=4, label=f"{est} level")
                    Vo = [results[n]["variants"][vname]["airspeed_mps"] for n in other]
                    yo = [results[n]["variants"][vname][est][metric][i] for n in other]
                    ax.plot(Vo, yo, "x", color=colours[est], ms=5, alpha=0.7)
                if metric == "mean_err_mps":
                    ax.axhline(0, color="k", lw=0.6)
                ax.set_title(f"{vname}: {label} of {comp} [m/s]", fontsize=9)
                ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("mean airspeed [m/s]")
    axes[0, 0].legend(fontsize=7, title="o-: level flights, x: others", title_fontsize=7)
    fig.tight_layout()
    return save_figure(fig, path)


def run(cfg, out_dir: Path) -> dict:
    """Fly and estimate every flight of conf/envelope.yaml; write envelope.{json,md,png}."""
    cfg = to_plain(cfg)
    out_dir = Path(out_dir)
    (out_dir / "flights").mkdir(parents=True, exist_ok=True)
    cfg["estimators"] = list(cfg.get("estimators") or ["vt", "ekf"])
    variants = list(cfg["variants"])
    variants[0] = {**variants[0], "primary": True}
    cfg["variants"] = variants
    plan = flights(cfg)  # every flight built (and checked) before anything runs
    for _, case, _ in plan.values():
        Setup.from_config({**cfg, "case": case})
    start = time.perf_counter()
    jobs = (delayed(run_flight)(cfg, n, kind, case, out_dir) for n, (kind, case, _) in plan.items())
    results = {}
    runner = Parallel(n_jobs=int(cfg.get("n_jobs", 1)), return_as="generator")
    with tqdm(total=len(plan), desc="envelope", unit="flight") as bar:
        for name, res in zip(plan, runner(jobs), strict=True):
            res["reference"] = plan[name][2]
            results[name] = res
            bar.update(1)
    chk = checks(results, cfg)
    out = {
        "versions": versions(),
        "estimators": cfg["estimators"],
        "variants": [v["name"] for v in variants],
        "flights": results,
        "checks": chk,
        "wall_time_s": time.perf_counter() - start,
    }
    write_json(out_dir / "envelope.json", out)
    write_text(out_dir / "envelope.md", markdown(results, chk, cfg))
    figure(results, cfg, out_dir / "envelope.png")
    return out
