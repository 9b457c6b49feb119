"""Property tests: damaged logs give a finite estimate or the project's own error, never a
traceback from deep inside, a NaN estimate or a half-written file."""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rotorwind.errors import ConfigError, RotorwindError
from rotorwind.flight.logio import write_table
from rotorwind.flight.run import Setup, fly
from rotorwind.paths import CONF_DIR
from rotorwind.tasks import estimate as estimate_task


@pytest.fixture(scope="module")
def base_log():
    def y(rel):
        return yaml.safe_load((CONF_DIR / rel).read_text())

    case = y("case/case3.yaml")
    case.update(duration_s=0.4, window_s=[0.0, 0.4])
    cfg = {
        "vehicle": y("vehicle/shrouded_fan.yaml"),
        "controller": y("controller/lqr.yaml"),
        "sim": y("sim/default.yaml"),
        "sensors": y("sensors/paper.yaml"),
        "case": case,
    }
    return fly(Setup.from_config(cfg), progress=False).log


def _cfg(log_path, estimator, *extra):
    """The estimate config for a 0.4 s log: scored from t = 0 (the default 10 s is refused)."""
    cfg = copy.deepcopy(_composed(estimator, *extra))
    cfg.log = str(log_path)  # what `log=PATH` gives: estimate.yaml interpolates no ${log}
    return cfg


@functools.cache
def _composed(estimator, *extra):
    """Hydra's compose once per estimator (~0.6 CPU-s a call, 25+ calls); `log` set by _cfg."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(
            "estimate",
            overrides=[
                "log=placeholder",
                f"estimator={estimator}",
                "sensors.vt_uses_true_state=false",
                "score_from_s=0",
                *extra,
            ],
        )


CORRUPTIONS = ("shuffle", "nan_burst", "inf", "constant", "huge", "truncate", "degrees", "none")


@settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    kind=st.sampled_from(CORRUPTIONS),
    estimator=st.sampled_from(["vt", "ekf"]),
    seed=st.integers(0, 10_000),
    fmt=st.sampled_from(["csv", "parquet"]),
)
def test_damaged_logs(tmp_path_factory, base_log, kind, estimator, seed, fmt):
    rng = np.random.default_rng(seed)
    log = copy.deepcopy(base_log)
    n = log.n
    col = int(rng.integers(0, 12))
    if kind == "shuffle":
        perm = rng.permutation(n)
        for name in ("t", "state", "accel", "controls", "wind_true"):
            setattr(log, name, getattr(log, name)[perm])
    elif kind == "nan_burst":
        i = int(rng.integers(0, n - 5))
        log.state[i : i + int(rng.integers(1, 6)), col] = np.nan
        log.accel[i : i + 3] = np.nan
    elif kind == "inf":
        log.state[int(rng.integers(0, n)), col] = np.inf
    elif kind == "constant":
        log.state[:, col] = log.state[0, col]
    elif kind == "huge":
        log.state[int(rng.integers(0, n)), col] = 10.0 ** float(rng.uniform(3, 300))
    elif kind == "degrees":
        log.state[:, 3:6] = np.degrees(log.state[:, 3:6]) + 30.0
    out = tmp_path_factory.mktemp("damaged")
    path = out / f"log.{fmt}"
    try:
        write_table(log, path)
    except RotorwindError:
        assert kind != "none", "an undamaged log must be written"
        return  # refused already when writing: fine
    if kind == "truncate" and fmt == "csv":
        text = path.read_text()
        path.write_text(text[: int(len(text) * rng.uniform(0.2, 0.95))])
    run_dir = out / "run"
    run_dir.mkdir()
    try:
        result = estimate_task.run(_cfg(path, estimator), run_dir)
    except RotorwindError:
        assert kind != "none", "an undamaged log must be estimated, not refused"
        assert not any(p.name.endswith(".tmp") for p in run_dir.iterdir())
        return
    assert np.isfinite(result["mean_est_mps"]).all()
    assert {"estimate.npz", "estimate.json", "estimate.png"} <= {p.name for p in run_dir.iterdir()}


@pytest.fixture(scope="module")
def undamaged_runs(tmp_path_factory, base_log):
    """run(fmt, estimator) -> (task result, run folder) of the undamaged log written as fmt,
    each estimated once: the csv runs serve both tests below."""
    root = tmp_path_factory.mktemp("undamaged")
    done = {}

    def run(fmt, estimator):
        if (fmt, estimator) not in done:
            path = root / f"log.{fmt}"
            if fmt == "npz" and not path.exists():
                base_log.save(path)
            elif not path.exists():
                write_table(base_log, path)
            run_dir = root / f"run_{fmt}_{estimator}"
            run_dir.mkdir()
            done[fmt, estimator] = estimate_task.run(_cfg(path, estimator), run_dir), run_dir
        return done[fmt, estimator]

    return run


UNDAMAGED = pytest.mark.xdist_group("robustness_undamaged")  # one worker shares the csv runs


@pytest.mark.slow
@UNDAMAGED
@pytest.mark.parametrize("estimator", ["vt", "ekf"])
def test_csv_and_parquet_give_the_npz_estimate(undamaged_runs, estimator):
    """Issue 6: the same flight from .npz, .csv and .parquet gives the same estimate (1e-9).
    The VT reads the measured state here (tables carry no truth state)."""
    walls = {}
    for fmt in ("npz", "csv", "parquet"):
        run_dir = undamaged_runs(fmt, estimator)[1]
        walls[fmt] = np.load(run_dir / "estimate.npz")["wind"]
    assert np.abs(walls["csv"] - walls["npz"]).max() < 1e-9
    assert np.abs(walls["parquet"] - walls["npz"]).max() < 1e-9


@UNDAMAGED
def test_undamaged_log_is_estimated(undamaged_runs):
    """The "none" corruption always runs, whatever hypothesis draws: both estimators finish,
    and the VT obeys its rate bound |dw/dt| <= a_MAX from w(0) = 0."""
    results = {}
    for estimator in ("vt", "ekf"):
        results[estimator] = undamaged_runs("csv", estimator)[0]
        assert np.isfinite(results[estimator]["rmse_mps"]).all()
        assert results[estimator]["score_window_s"][0] == 0.0
    vt = np.array(results["vt"]["mean_est_mps"])
    # |w(t)| <= a_MAX t => |mean over [0, T]| <= a_MAX T / 2 = 0.2 m/s (measured 0.187)
    assert np.linalg.norm(vt) <= 1.0 * 0.4 / 2
    # and it heads for the case-3 wind (+1, +1, -1): measured (0.126, 0.103, -0.093)
    assert (np.sign(vt) == np.sign(results["vt"]["mean_true_mps"])).all()


def test_score_window_past_the_log_is_refused(tmp_path, base_log):
    """Issue 13.3: a 0.4 s log scored from 10 s is refused, naming the key (no silent fallback
    to the whole record)."""
    path = tmp_path / "log.npz"
    base_log.save(path)
    with pytest.raises(ConfigError, match="'score_from_s': 10.0 s is past the end of the log"):
        estimate_task.run(_cfg(path, "ekf", "score_from_s=10"), tmp_path)
    assert not (tmp_path / "estimate.npz").exists()
