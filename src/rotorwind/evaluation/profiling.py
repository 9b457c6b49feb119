"""Where the time of each `make bench` figure goes (issue 14): a cProfile of each figure.

    python -m rotorwind.evaluation.profiling [OUT.json] [batch_flights] [figure,figure,...]
    python -m rotorwind.evaluation.profiling --ab [vt,ekf] [repeats]   (folded vs unfolded)
    python -m rotorwind.evaluation.profiling --ab-vt OLD_VT.py [repeats] [flights,s|-] [overrides]
        (this VT against an older vt.py, e.g. `git show 0fe74ab:src/rotorwind/estimation/vt.py`)

Runs the bench config's case-3 flight, then the VT, EKF, ekf_accel, smoother and the batched
VT under cProfile, one figure at a time, and reports per figure the hot functions' share of
the figure's profiled time (own time, "tottime", and with callees, "cumtime") and their
microseconds per call.  Shares and per-call ratios, not seconds: the profiler's own overhead
and a loaded machine inflate the absolute times.
"""

from __future__ import annotations

import cProfile
import json
import os
import pstats
import sys
import time

FIGURES = ("simulation", "vt", "ekf", "ekf_accel", "smoother", "vt_batch")


# Always reported (whatever their rank): the network evaluation and the autograd engine.
WATCH = ("export.py", "_evaluate"), ("nn_model.py", "__call__"), ("~", "run_backward")


def _watched(file: str, fn: str) -> bool:
    return any(file.endswith(f) and w in fn for f, w in WATCH)


def _rows(stats: pstats.Stats, total: float, top: int) -> list[dict]:
    """The `top` functions by own time and the WATCH ones: share of the figure [%], us per
    call."""
    out = []
    for (file, line, fn), (cc, nc, tt, ct, _) in stats.stats.items():
        out.append(
            {
                "function": f"{os.path.basename(file)}:{line}({fn})",
                "calls": nc,
                "tottime_pct": 100 * tt / total,
                "cumtime_pct": 100 * ct / total,
                "us_per_call": 1e6 * tt / max(nc, 1),
                "cum_us_per_call": 1e6 * ct / max(cc, 1),
            }
        )
    out = sorted(out, key=lambda r: -r["tottime_pct"])
    watched = [r for r in out[top:] if _watched(r["function"].split(":")[0], r["function"])]
    return out[:top] + watched


def profile_call(fn, top: int = 15) -> dict:
    """cProfile one call of fn(): wall time under the profiler and the hot functions."""
    prof = cProfile.Profile()
    start = time.perf_counter()
    prof.runcall(fn)
    wall = time.perf_counter() - start
    stats = pstats.Stats(prof)
    return {"profiled_wall_s": wall, "hot": _rows(stats, stats.total_tt, top)}


def profile_figures(cfg, batch_flights: int = 100, top: int = 15, figures=FIGURES) -> dict:
    """Profile of the bench figures (all by default) on the bench config's flight (case 3)."""
    import torch

    from ..config import to_plain
    from ..estimation.factory import build_estimator, coefficient_set, estimate
    from ..flight.run import Setup, fly
    from ..flight.sensors import SensorNoise
    from ..vehicle.params import VehicleParams
    from .bench import noisy_copies

    cfg = to_plain(cfg)
    torch.set_num_threads(int(cfg.get("threads", 1)))
    setup = Setup.from_config(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    log = fly(setup, progress=False).log
    out = {"flight_samples": log.n}
    if "simulation" in figures:
        out["simulation"] = profile_call(lambda: fly(setup, progress=False), top)
    for name in [f for f in ("vt", "ekf", "ekf_accel", "smoother") if f in figures]:
        est = build_estimator(cfg[name], params, sensors, coefs)
        estimate(est, log)  # warm-up: schedule tables, caches
        out[name] = profile_call(lambda est=est: estimate(est, log), top)
    if "vt_batch" in figures:
        vt = build_estimator(cfg["vt"], params, sensors, coefs)
        logs = noisy_copies(log, sensors, batch_flights)
        out["vt_batch"] = profile_call(lambda: estimate(vt, logs), top)
        out["vt_batch"]["flights"] = batch_flights
    return out


def ab_networks(cfg, names=("vt", "ekf"), repeats: int = 3) -> dict:
    """Wall times [s] of each estimator on the bench flight with the folded network
    evaluation and with the unfolded reference path, interleaved in one process (ABBA...),
    their median ratio and the largest wind difference [m/s]."""
    import numpy as np
    import torch

    from ..config import to_plain
    from ..estimation.factory import build_estimator, estimate
    from ..flight.run import Setup, fly
    from ..flight.sensors import SensorNoise
    from ..surrogate.export import load_coefficient_set
    from ..vehicle.params import VehicleParams

    cfg = to_plain(cfg)
    torch.set_num_threads(int(cfg.get("threads", 1)))
    setup = Setup.from_config(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    log = fly(setup, progress=False).log
    fast, ref = load_coefficient_set(None, params), load_coefficient_set(None, params)
    ref._evaluate = ref._evaluate_reference  # the unfolded path on this instance only
    out = {}
    for name in names:
        ests = {
            k: build_estimator(cfg[name], params, sensors, c)
            for k, c in (("ref", ref), ("fast", fast))
        }
        times, wind = {"ref": [], "fast": []}, {}
        for rep in range(repeats):
            for k in ("ref", "fast") if rep % 2 == 0 else ("fast", "ref"):
                start = time.perf_counter()
                wind[k] = estimate(ests[k], log)[0].wind
                times[k].append(time.perf_counter() - start)
        out[name] = {
            **{f"{k}_s": v for k, v in times.items()},
            "median_ratio_fast_over_ref": float(np.median(times["fast"]) / np.median(times["ref"])),
            "max_wind_difference_mps": float(np.abs(wind["ref"] - wind["fast"]).max()),
        }
    return out


def _old_vt_module(path):
    """An older `estimation/vt.py` (a file from git history) loaded as a sibling module."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("rotorwind.estimation._vt_ab", path)
    module = importlib.util.module_from_spec(spec)
    module.__package__ = "rotorwind.estimation"
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def ab_vt(
    cfg, old_path, repeats: int = 3, batch=None, old_overrides=None, old_layout: bool = True
) -> dict:
    """Wall times [s] of this VT and an older vt.py (`old_path`) on the bench flight,
    interleaved in one process (ABBA...), their median ratio and the largest wind difference
    [m/s].  The old one runs on the stacked-bmm network layout it had (`_BLOCK_DIAG_MAX = 0`)
    and with `old_overrides` of the VT config (its window and tolerance).  batch: (flights,
    seconds) for the batched VT on noisy copies of the flight's first seconds instead.
    old_layout=False: both on today's network layout (an A/B of vt.py alone)."""
    import numpy as np
    import torch

    from ..config import to_plain
    from ..estimation.factory import build_estimator, estimate
    from ..estimation.nn_model import network_model
    from ..flight.run import Setup, fly
    from ..flight.sensors import SensorNoise
    from ..surrogate import export
    from ..vehicle.params import VehicleParams
    from .bench import noisy_copies

    cfg = to_plain(cfg)
    torch.set_num_threads(int(cfg.get("threads", 1)))
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    log = fly(Setup.from_config(cfg), progress=False).log
    logs = [log] if batch is None else noisy_copies(log.slice(0, batch[1]), sensors, batch[0])
    new_coefs = export.load_coefficient_set(None, params)
    keep = export._BLOCK_DIAG_MAX
    export._BLOCK_DIAG_MAX = 0 if old_layout else keep
    try:
        old_coefs = export.load_coefficient_set(None, params)
        for group in export.GROUPS:  # fill the folded cache with the old layout
            old_coefs._fused(group, (0, 1, 2))
            old_coefs._fused(group, None)
    finally:
        export._BLOCK_DIAG_MAX = keep
    old_vt = _old_vt_module(old_path)
    old_cfg = {**cfg["vt"], **(old_overrides or {})}
    ests = {
        "new": build_estimator(cfg["vt"], params, sensors, new_coefs),
        "old": old_vt.VariationalEstimator(
            network_model(params, old_coefs), old_vt.VTConfig.from_config(old_cfg)
        ),
    }
    warm = [lg.slice(0.0, 1.0) for lg in logs[:2]]
    for est in ests.values():  # untimed: each coefficient set builds its schedule on first use
        estimate(est, warm)
    times, wind, sweeps = {"old": [], "new": []}, {}, {}
    for rep in range(repeats):
        for k in ("old", "new") if rep % 2 == 0 else ("new", "old"):
            start = time.perf_counter()
            res = estimate(ests[k], logs)
            times[k].append(time.perf_counter() - start)
            wind[k] = np.stack([r.wind for r in res])
            sweeps[k] = res[0].diagnostics.get("sweeps")
    return {
        **{f"{k}_s": v for k, v in times.items()},
        "sweeps": sweeps,
        "flight_steps": len(logs) * logs[0].n,
        "median_ratio_new_over_old": float(np.median(times["new"]) / np.median(times["old"])),
        "max_wind_difference_mps": float(np.abs(wind["old"] - wind["new"]).max()),
        "load_average_1min": os.getloadavg()[0],
    }


def bench_config(overrides=()):
    """The composed bench config (vt, ekf, ekf_accel, smoother)."""
    from hydra import compose, initialize_config_dir

    from ..paths import CONF_DIR

    extra = list(overrides)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("bench", overrides=extra)


def main(argv) -> None:
    if len(argv) > 1 and argv[1] == "--ab":  # --ab [vt,ekf]: folded vs unfolded networks
        names = tuple(argv[2].split(",")) if len(argv) > 2 else ("vt", "ekf")
        repeats = int(argv[3]) if len(argv) > 3 else 3
        print(json.dumps(ab_networks(bench_config(), names, repeats), indent=1))
        return
    # --ab-vt OLD_VT.py [repeats] [flights,s | -] [overrides]: OLD_VT.py with 0fe74ab's settings
    # and network layout; --ab-vt-same: with today's settings and layout (vt.py alone)
    if len(argv) > 2 and argv[1] in ("--ab-vt", "--ab-vt-same"):
        repeats = int(argv[3]) if len(argv) > 3 else 3
        batch = None
        if len(argv) > 4 and argv[4] != "-":
            n, seconds = argv[4].split(",")
            batch = (int(n), float(seconds))
        # the old VT's own settings at 0fe74ab (window 800, tol 1e-11): conf/estimator/vt.yaml
        same = argv[1] == "--ab-vt-same"
        old = None if same else {"window_samples": 800, "tol_mps": 1e-11}
        cfg = bench_config(argv[5:])  # e.g. case=case1 case.duration_s=20
        print(json.dumps(ab_vt(cfg, argv[2], repeats, batch, old, not same), indent=1))
        return
    path = argv[1] if len(argv) > 1 else "profile.json"
    flights = int(argv[2]) if len(argv) > 2 else 100
    figures = tuple(argv[3].split(",")) if len(argv) > 3 else FIGURES
    out = profile_figures(bench_config(), flights, figures=figures)
    with open(path, "w") as fh:
        json.dump(out, fh, indent=1)
    for name in figures:
        print(f"== {name}: {out[name]['profiled_wall_s']:.2f} s under cProfile")
        for r in out[name]["hot"]:
            print(
                f"  {r['tottime_pct']:5.1f} % own {r['cumtime_pct']:5.1f} % cum "
                f"{r['us_per_call']:9.2f} us/call x{r['calls']:>8} {r['function']}"
            )


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    main(sys.argv)
