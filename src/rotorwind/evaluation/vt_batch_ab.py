"""Same-process A/B of the batched VT (issue 14): this tree's VT against an older vt.py.

    python -m rotorwind.evaluation.vt_batch_ab OLD_VT.py [flights] [seconds] [repeats] [k=v,...]
    (OLD_VT.py e.g. from `git show REV:src/rotorwind/estimation/vt.py > /tmp/vt_old.py`)
    python -m rotorwind.evaluation.vt_batch_ab --float32 OUT.json   (the accuracy check)

Both VTs run on the same network model object, on `flights` noisy copies of the bench
flight's first `seconds` (`bench.noisy_copies`), interleaved (ABBA...), once with the copies
read through their shared true state (`vt_batch_flight_steps_per_s`) and once through each
copy's own measured state (`vt_batch_measured_flight_steps_per_s`).  `k=v` overrides the new
VT's config only (e.g. batch_network_dtype=float64).  Reports process CPU time beside wall
time: on a shared machine the CPU time is the steadier of the two.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np
import torch

MODES = {"true": True, "measured": False}  # mode -> use_true_state


def _timed(fn) -> tuple[float, float, object]:
    wall, cpu = time.perf_counter(), time.process_time()
    out = fn()
    return time.perf_counter() - wall, time.process_time() - cpu, out


def _summary(times: dict, winds: dict, flight_steps: int) -> dict:
    out = {}
    for k in ("wall", "cpu"):
        old, new = (np.asarray(times[v][k]) for v in ("old", "new"))
        out[f"old_{k}_s"], out[f"new_{k}_s"] = old.round(3).tolist(), new.round(3).tolist()
        out[f"median_ratio_new_over_old_{k}"] = float(np.median(new) / np.median(old))
        for v, t in (("old", old), ("new", new)):  # per wall second / per CPU second
            out[f"{v}_flight_steps_per_{k}_s"] = float(flight_steps / np.median(t))
    out["max_wind_difference_mps"] = float(np.abs(winds["old"] - winds["new"]).max())
    return out


def ab(old_path: str, flights: int, seconds: float, repeats: int, overrides: dict) -> dict:
    """{mode: wall and CPU times [s] of both VTs, median ratios, flight-steps per second,
    max |wind difference| [m/s]} for the two bench modes."""
    from ..config import to_plain
    from ..estimation.factory import build_estimator, coefficient_set, estimate
    from ..flight.run import Setup, fly
    from ..flight.sensors import SensorNoise
    from ..vehicle.params import VehicleParams
    from .bench import noisy_copies
    from .profiling import _old_vt_module, bench_config

    cfg = to_plain(bench_config([f"case.duration_s={max(2.0, seconds + 0.5)}"]))
    torch.set_num_threads(int(cfg.get("threads", 1)))
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    log = fly(Setup.from_config(cfg), progress=False).log
    logs = noisy_copies(log.slice(0, seconds), sensors, flights)
    old_vt = _old_vt_module(old_path)
    out = {"flights": flights, "samples": logs[0].n, "overrides": overrides}
    for mode, truth in MODES.items():
        vcfg = {**cfg["vt"], "use_true_state": truth}
        new = build_estimator({**vcfg, **overrides}, params, sensors, coefs)
        ests = {
            "new": new,
            "old": old_vt.VariationalEstimator(new.model, old_vt.VTConfig.from_config(vcfg)),
        }
        for est in ests.values():  # untimed warm-up (schedule and caches)
            estimate(est, logs[:3])
        times = {k: {"wall": [], "cpu": []} for k in ests}
        winds = {}
        for rep in range(repeats):
            for k in ("old", "new") if rep % 2 == 0 else ("new", "old"):
                wall, cpu, res = _timed(lambda est=ests[k]: estimate(est, logs))
                times[k]["wall"].append(wall)
                times[k]["cpu"].append(cpu)
                winds[k] = np.stack([r.wind for r in res])
        out[mode] = _summary(times, winds, flights * logs[0].n)
    out["load_average_1min"] = os.getloadavg()[0]
    return out


def _envelope_and_cases() -> tuple[dict, dict]:
    """The envelope config and name -> case of every envelope flight and the five cases."""
    from hydra import compose, initialize_config_dir

    from ..config import to_plain
    from ..evaluation.evaluate import case_config
    from ..experiments.envelope import flights
    from ..flight.cases import fit_to_duration
    from ..paths import CONF_DIR

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = to_plain(compose("envelope"))
    cases = {name: case for name, (_, case, _) in flights(cfg).items()}
    for i in range(1, 6):
        cases[f"case{i}"] = fit_to_duration(case_config(f"case{i}", None, None))
    return cfg, cases


def _flown(cfg, cases, variant) -> dict:
    """(samples, dt) -> [(name, case, log)]: the variant's flights grouped for one batch each
    (noise-free: the five cases only, for time on the shared machine)."""
    from ..flight.run import Setup, fly

    sensors = {**cfg["sensors"], **(variant.get("sensors") or {})}
    groups = {}
    for name, case in cases.items():
        if variant["name"] != "realistic" and not name.startswith("case"):
            continue
        log = fly(Setup.from_config({**cfg, "sensors": sensors, "case": case}), False).log
        groups.setdefault((log.n, float(log.t[1] - log.t[0])), []).append((name, case, log))
    return groups


def float32_accuracy() -> dict:
    """{variant/flight: max |delta wind|, max |delta window mean| [m/s]} of the batched
    (sequential) solver with float32 against float64 networks, and the worst of each."""
    from ..estimation.factory import build_estimator, coefficient_set, estimate
    from ..evaluation.evaluate import estimator_config
    from ..flight.sensors import SensorNoise
    from ..vehicle.params import VehicleParams

    torch.set_num_threads(1)
    cfg, cases = _envelope_and_cases()
    params = VehicleParams.from_config(cfg["vehicle"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    design = SensorNoise.from_config(cfg["sensors"])
    out = {}
    for variant in cfg["variants"]:
        for items in _flown(cfg, cases, variant).values():
            vcfg = {**estimator_config(cfg, "vt", items[0][1], variant), "solver": "sequential"}
            logs = [log for _, _, log in items]
            winds = {}
            for dtype in ("float64", "float32"):
                est = build_estimator({**vcfg, "batch_network_dtype": dtype}, params, design, coefs)
                winds[dtype] = [e.wind for e in estimate(est, logs)]
            pairs = zip(items, winds["float64"], winds["float32"], strict=True)
            for (name, case, log), a, b in pairs:
                d = a - b
                window = log.t >= case["window_s"][0] - 1e-9
                out[f"{variant['name']}/{name}"] = {
                    "max_abs_dwind_mps": float(np.abs(d).max()),
                    "max_abs_dwindow_mean_mps": float(np.abs(d[window].mean(0)).max()),
                }
    worst = {k: max(v[k] for v in out.values()) for k in next(iter(out.values()))}
    return {"flights": out, "worst": worst}


def main(argv) -> None:
    if argv[1] == "--float32":
        from ..atomic import write_json

        res = float32_accuracy()
        write_json(argv[2], res)
        print(json.dumps(res["worst"]))
        return
    old = argv[1]
    flights = int(argv[2]) if len(argv) > 2 else 1000
    seconds = float(argv[3]) if len(argv) > 3 else 1.0
    repeats = int(argv[4]) if len(argv) > 4 else 4
    overrides = dict(kv.split("=", 1) for kv in argv[5].split(",")) if len(argv) > 5 else {}
    print(json.dumps(ab(old, flights, seconds, repeats, overrides), indent=1))


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    main(sys.argv)
