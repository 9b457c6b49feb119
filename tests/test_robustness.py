"""Property tests: damaged logs give a finite estimate or the project's own error, never a
traceback from deep inside, a NaN estimate or a half-written file."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from rotorwind.errors import RotorwindError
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


def _cfg(log_path, estimator):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(
            "estimate",
            overrides=[
                f"log={log_path}",
                f"estimator={estimator}",
                "coefficients=analytic",
                "progress=false",
                "sensors.vt_uses_true_state=false",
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
        return  # refused already when writing: fine
    if kind == "truncate" and fmt == "csv":
        text = path.read_text()
        path.write_text(text[: int(len(text) * rng.uniform(0.2, 0.95))])
    run_dir = out / "run"
    run_dir.mkdir()
    try:
        result = estimate_task.run(_cfg(path, estimator), run_dir)
    except RotorwindError:
        assert not any(p.name.endswith(".tmp") for p in run_dir.iterdir())
        return
    assert np.isfinite(result["mean_est_mps"]).all()
    assert {"estimate.npz", "estimate.json", "estimate.png"} <= {p.name for p in run_dir.iterdir()}


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["vt", "ekf"])
def test_csv_and_parquet_give_the_npz_estimate(tmp_path, base_log, estimator):
    """Issue 6: the same flight from .npz, .csv and .parquet gives the same estimate (1e-9).
    The VT reads the measured state here (tables carry no truth state)."""
    walls = {}
    for fmt in ("npz", "csv", "parquet"):
        path = tmp_path / f"log.{fmt}"
        if fmt == "npz":
            base_log.save(path)
        else:
            write_table(base_log, path)
        run_dir = tmp_path / f"run_{fmt}"
        run_dir.mkdir()
        estimate_task.run(_cfg(path, estimator), run_dir)
        walls[fmt] = np.load(run_dir / "estimate.npz")["wind"]
    assert np.abs(walls["csv"] - walls["npz"]).max() < 1e-9
    assert np.abs(walls["parquet"] - walls["npz"]).max() < 1e-9
