"""`scripts/bench.py`: medians of the simulation, VT, EKF and batched-VT wall times."""

from __future__ import annotations

import dataclasses
import os
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..atomic import write_json
from ..config import to_plain
from ..estimation.factory import build_estimator, coefficient_set, estimate
from ..flight.log import FlightLog
from ..flight.run import Setup, fly, versions
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams


def _median_time(fn, repeats: int, bar) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
        bar.update(1)
    return statistics.median(times)


def noisy_copies(log: FlightLog, sensors: SensorNoise, n: int, seed: int = 1) -> list[FlightLog]:
    """n logs of the same flight with independently drawn sensor noise."""
    rngs = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(n)]
    out = []
    for rng in rngs:
        state, accel = sensors.measure(log.state_true, log.accel_true, rng)
        out.append(dataclasses.replace(log, state=state, accel=accel))  # truth arrays shared
    return out


def bench(cfg, out_dir: Path) -> dict:
    """Median wall times [s] of the simulation, VT and EKF on one flight, the batched VT's
    flight-steps per second, and the EKF/VT ratio beside the paper's; writes bench.json."""
    cfg = to_plain(cfg)
    torch.set_num_threads(int(cfg.get("threads", 1)))
    repeats = int(cfg.get("repeats", 3))
    setup = Setup.from_config(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    vt = build_estimator(cfg["vt"], params, sensors, coefs)
    ekf = build_estimator(cfg["ekf"], params, sensors, coefs)
    out = {"case": setup.case.name}
    with tqdm(total=4 * repeats + 1, desc="bench", unit="run") as bar:
        flight = fly(setup, progress=False)
        log = flight.log
        out["sim_s"] = _median_time(lambda: fly(setup, progress=False), repeats, bar)
        out["vt_s"] = _median_time(lambda: estimate(vt, log), repeats, bar)
        out["ekf_s"] = _median_time(lambda: estimate(ekf, log), repeats, bar)
        n = int(cfg.get("batch_flights", 1000))
        logs = noisy_copies(log, sensors, n)
        batch_s = _median_time(lambda: estimate(vt, logs), max(1, repeats // 3), bar)
        bar.update(repeats - max(1, repeats // 3))
        out["vt_batch_flights"] = n
        out["vt_batch_s"] = batch_s
        out["vt_batch_flight_steps_per_s"] = n * log.n / batch_s
        bar.update(1)
    out["ekf_over_vt"] = out["ekf_s"] / out["vt_s"]
    out["paper_ekf_over_vt"] = list(cfg["paper"]["timing"]["ekf_over_vt"])  # the paper's 2-3x
    out["flight_samples"] = log.n
    out["machine"] = {
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        **versions(),
    }
    write_json(Path(out_dir) / "bench.json", out)
    return out
