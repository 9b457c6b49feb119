"""Issue 14: the Monte Carlo's flights flown in one batch are fly()'s flights, and the batched
Monte Carlo (evaluation/monte_carlo.py) gives the per-seed evaluation's numbers."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from rotorwind.config import to_plain
from rotorwind.errors import ConfigError
from rotorwind.flight.batch_simulate import fly_batch
from rotorwind.flight.run import Setup, fly
from rotorwind.paths import CONF_DIR

TOL = 1e-9  # measured (2 s, 3 seeds): true state 5.6e-17, noisy state 8.9e-16, accel 3.6e-15


def _cfg(name, overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose(name, overrides=overrides)


def _setup(case, seed, duration=2.0):
    over = [f"case={case}", f"case.seed={seed}", f"case.duration_s={duration}"]
    return Setup.from_config(_cfg("simulate", over))


@pytest.mark.parametrize(("engine", "chunk"), [("auto", 512), ("arrays", 2), ("arrays", 512)])
def test_batched_seeds_are_fly(engine, chunk):
    """Three seeds of case 5 (sinusoid + turbulence), compiled one by one, and as numpy
    arrays in chunks of 2 (two chunks) and in one: every logged array of each flight is
    fly()'s, and the seeds' flights differ."""
    setups = [_setup("case5", s) for s in (0, 1, 2)]
    flights = fly_batch(setups, chunk=chunk, engine=engine)
    for setup, got in zip(setups, flights, strict=True):
        want = fly(setup, progress=False)
        for name in ("state", "accel", "state_true", "accel_true", "controls", "state_dot_true"):
            diff = np.abs(getattr(got.log, name) - getattr(want.log, name)).max()
            assert diff <= TOL, (name, diff)
        np.testing.assert_array_equal(got.log.wind_true, want.log.wind_true)
        assert got.log.meta["seed"] == want.log.meta["seed"]
        assert got.result.refreshes == want.result.refreshes
    assert np.abs(flights[0].log.wind_true - flights[1].log.wind_true).max() > 0.01


def test_batch_refuses_mixed_setups():
    with pytest.raises(ConfigError, match="same vehicle, sim config and duration"):
        fly_batch([_setup("case3", 0, 1.0), _setup("case3", 1, 2.0)])


def test_monte_carlo_batch_equals_the_per_seed_evaluation(tmp_path):
    """Two seeds of case 3 (3 s, VT only): DIR/seed=K/results.json and the summary are
    written, and seed 1's VT errors equal evaluate() run for seed 1 with its own flight
    (measured difference 0 to 1e-15 m/s)."""
    from rotorwind.evaluation.evaluate import evaluate
    from rotorwind.evaluation.monte_carlo import run

    over = ["n_seeds=2", "cases=[case3]", "duration_s=3", "estimators=[vt]"]
    cfg = to_plain(_cfg("monte_carlo", over))
    res = run(cfg, tmp_path / "mc")
    assert res["seeds"] == [0, 1]
    agg = json.loads((tmp_path / "mc" / "summary" / "aggregate.json").read_text())
    assert agg["runs"] == 2 and sorted(agg["seeds"]) == [0, 1]
    batch = json.loads((tmp_path / "mc" / "seed=1" / "results.json").read_text())
    single = evaluate({**cfg, "seed": 1}, tmp_path / "single")
    for m in ("mean_err_mps", "rmse_mps", "max_abs_err_mps"):
        got = np.asarray(batch["cases"]["case3"]["vt"][m])
        want = np.asarray(single["cases"]["case3"]["vt"][m])
        assert np.abs(got - want).max() <= 1e-9, m


@pytest.mark.parametrize("key,value", [("n_seeds", 0), ("first_seed", -1), ("cases", [])])
def test_bad_monte_carlo_config_names_the_key(tmp_path, key, value):
    """No seeds, a negative seed, no case: ConfigError naming the key, before any flight."""
    from rotorwind.evaluation.monte_carlo import run

    cfg = {**to_plain(_cfg("monte_carlo", [])), key: value}
    with pytest.raises(ConfigError, match=key):
        run(cfg, tmp_path)
