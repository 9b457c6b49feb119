"""Same-process A/B of the batched VT (issue 14): this tree's VT against an older vt.py.

    python -m rotorwind.evaluation.vt_batch_ab OLD_VT.py [flights] [seconds] [repeats] [k=v,...]
    (OLD_VT.py e.g. from `git show REV:src/rotorwind/estimation/vt.py > /tmp/vt_old.py`)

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


def main(argv) -> None:
    old = argv[1]
    flights = int(argv[2]) if len(argv) > 2 else 1000
    seconds = float(argv[3]) if len(argv) > 3 else 1.0
    repeats = int(argv[4]) if len(argv) > 4 else 4
    overrides = dict(kv.split("=", 1) for kv in argv[5].split(",")) if len(argv) > 5 else {}
    print(json.dumps(ab(old, flights, seconds, repeats, overrides), indent=1))


if __name__ == "__main__":
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    main(sys.argv)
