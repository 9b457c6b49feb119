"""`scripts/bench.py`: medians of the simulation, VT, EKF, ekf_accel, smoother and batched-VT
wall times, the VT's numpy floor (`vt_floor`) and the goals of issue 14, in bench.json."""

from __future__ import annotations

import dataclasses
import os
import platform
import statistics
import time
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from ..atomic import write_json
from ..config import to_plain
from ..estimation.factory import batch_for, build_estimator, coefficient_set, estimate
from ..flight.log import FlightLog
from ..flight.run import Setup, fly, versions
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams
from .vt_floor import vt_floor_seconds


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


def cpu_model() -> str | None:
    """The CPU's model name from /proc/cpuinfo (Linux), else None."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return None


def machine() -> dict:
    """What the figures were measured on."""
    return {
        "processor": platform.processor() or None,
        "cpu_model": cpu_model(),
        "cpu_count": os.cpu_count(),
        "torch_threads": torch.get_num_threads(),
        "load_average_1min": os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
        **versions(),
    }


def vt_floor(vt, log, repeats: int, bar) -> float:
    """Median wall time [s] of the VT's numpy floor on one flight (`vt_floor`)."""
    b = batch_for(vt, log)
    rho, beta = vt.cfg.recursion(b.dt)
    coefs = vt.model.loads.coefs
    args = (coefs, vt.model, b.state[0], b.controls[0], b.meas[0], b.dt, vt.cfg.a_max, rho, beta)
    return statistics.median(_timed_floor(args, bar) for _ in range(repeats))


def _timed_floor(args, bar) -> float:
    t = vt_floor_seconds(*args)
    bar.update(1)
    return t


def _interleaved_medians(runs: dict, repeats: int, bar) -> dict:
    """{key: median wall time [s]} of each run, the runs taken in turn (forwards, then
    backwards, ...) rather than each `repeats` times in a row: this host's speed moves by up
    to 40 % within a minute, and the ratios between the figures (EKF / VT, smoother / EKF)
    should compare runs of one moment, not of two phases."""
    times = {k: [] for k in runs}
    for r in range(repeats):
        for key in runs if r % 2 == 0 else list(runs)[::-1]:
            start = time.perf_counter()
            runs[key]()
            times[key].append(time.perf_counter() - start)
            bar.update(1)
    return {k: statistics.median(v) for k, v in times.items()}


def _estimator_runs(est_cfgs: dict, params, sensors, coefs, log) -> dict:
    """{"<name>_s": one estimate of the log} for each estimator config."""
    out = {}
    for name, est_cfg in est_cfgs.items():
        est = build_estimator(est_cfg, params, sensors, coefs)
        out[f"{name}_s"] = lambda est=est: estimate(est, log)
    return out


def sim_batch(setup, n: int, duration: float, bar) -> dict:
    """Batched simulator (`flight.batch_simulate`) on n flights of the case, `duration` [s]
    each: wall time and simulator steps (RK4 at sim.dt) per second over all flights."""
    from ..flight.batch_simulate import batch_simulate, level_ensemble

    *args, wind_left = level_ensemble(setup, n, duration)
    start = time.perf_counter()
    batch_simulate(*args, wind_left=wind_left)
    wall = time.perf_counter() - start
    bar.update(1)
    n_steps = args[4]
    return {
        "sim_batch_flights": n,
        "sim_batch_duration_s": duration,
        "sim_batch_s": wall,
        "sim_batch_flight_steps_per_s": n * n_steps / wall,
    }


def bench(cfg, out_dir: Path) -> dict:
    """Median wall times [s] of the simulation and every estimator on one flight, the batched
    VT's flight-steps per second, the VT's numpy floor, the ratios the goals are set on, the
    machine; writes bench.json."""
    cfg = to_plain(cfg)
    torch.set_num_threads(int(cfg.get("threads", 1)))
    repeats = int(cfg.get("repeats", 3))
    setup = Setup.from_config(cfg)
    params = VehicleParams.from_config(cfg["vehicle"])
    sensors = SensorNoise.from_config(cfg["sensors"])
    coefs = coefficient_set(cfg.get("coefficients", "networks"), params, cfg.get("checkpoints"))
    est_cfgs = {
        "vt": cfg["vt"],
        "ekf": cfg["ekf"],
        "ekf_accel": cfg["ekf_accel"],
        "smoother": cfg["smoother"],
    }
    out = {"case": setup.case.name}
    with tqdm(total=7 * repeats + 3, desc="bench", unit="run") as bar:
        flight = fly(setup, progress=False)
        log = flight.log
        bar.update(1)
        runs = {"sim_s": lambda: fly(setup, progress=False)}
        runs.update(_estimator_runs(est_cfgs, params, sensors, coefs, log))
        out.update(_interleaved_medians(runs, repeats, bar))
        vt = build_estimator(cfg["vt"], params, sensors, coefs)
        out["vt_floor_s"] = vt_floor(vt, log, repeats, bar)
        n = int(cfg.get("batch_flights", 1000))
        logs = noisy_copies(log, sensors, n)
        batch_s = _median_time(lambda: estimate(vt, logs), max(1, repeats // 3), bar)
        bar.update(repeats - max(1, repeats // 3))
        out["vt_batch_flights"] = n
        # the batched (sequential) solver's networks: float32 or float64 (conf/estimator/vt.yaml)
        out["vt_batch_network_dtype"] = vt.cfg.batch_network_dtype
        # the sequential solver's model: the compiled kernel (numba) or torch (conf: kernel)
        out["vt_batch_kernel"] = "numba" if vt._kernel() is not None else "torch"
        out["vt_batch_s"] = batch_s
        out["vt_batch_flight_steps_per_s"] = n * log.n / batch_s
        # The copies share the true state, which the VT above reads (the paper's setting): its
        # zero-wind metric is computed once for all of them. Read through each copy's own
        # measured state, no two flights are alike: what a realistic ensemble gets.
        vt_meas = build_estimator({**cfg["vt"], "use_true_state": False}, params, sensors, coefs)
        meas_s = _median_time(lambda: estimate(vt_meas, logs), 1, bar)
        out["vt_batch_measured_s"] = meas_s
        out["vt_batch_measured_flight_steps_per_s"] = n * log.n / meas_s
        out.update(
            sim_batch(
                setup,
                int(cfg.get("sim_batch_flights", 1000)),
                float(cfg.get("sim_batch_duration_s", 5.0)),
                bar,
            )
        )
    out["ekf_over_vt"] = out["ekf_s"] / out["vt_s"]
    out["smoother_over_ekf"] = out["smoother_s"] / out["ekf_s"]
    out["ekf_accel_over_ekf"] = out["ekf_accel_s"] / out["ekf_s"]
    out["vt_over_floor"] = out["vt_s"] / out["vt_floor_s"]
    out["paper_ekf_over_vt"] = list(cfg["paper"]["timing"]["ekf_over_vt"])  # the paper's 2-3x
    out["goals"] = dict(cfg["goals"])
    out["flight_samples"] = log.n
    out["machine"] = machine()
    write_json(Path(out_dir) / "bench.json", out)
    return out
