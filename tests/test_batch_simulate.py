"""Issue 14.4: the batched simulator flies the same closed loop as the single-flight one.

Each flight's inputs (model, controller, wind arrays, initial state) are captured from
`flight.run.fly` (the controller copied before it flies), then the flights are flown together
by `batch_simulate`; states, controls, wind, accelerometer and gain refreshes must agree.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

import rotorwind.flight.run as run
from rotorwind.errors import ConfigError
from rotorwind.flight.batch_simulate import batch_simulate
from rotorwind.paths import CONF_DIR

SIMULATE = run.simulate  # the real one: a second capture must not wrap the first
TOL = 1e-9  # measured over 1 s: state 2.5e-17, controls 7e-18, accel 3.6e-15, state_dot 5.7e-15


def _setup(case: str, duration: float, seed: int | None = None):
    over = [f"case={case}", f"case.duration_s={duration}"]
    if seed is not None:
        over.append(f"case.seed={seed}")
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("simulate", overrides=over)
    return run.Setup.from_config(cfg)


def _captured(setup, monkeypatch):
    """fly(setup) with the arguments its simulate() call got (controller copied first)."""
    got = {}
    original = SIMULATE

    def capture(model, sas, wind_half, x0, n_steps, cfg, **kw):
        got.update(model=model, sas=copy.deepcopy(sas), wind_half=wind_half, x0=x0)
        got.update(n_steps=n_steps, cfg=cfg, **kw)
        return original(model, sas, wind_half, x0, n_steps, cfg, **kw)

    monkeypatch.setattr(run, "simulate", capture)
    flight = run.fly(setup, progress=False)
    return flight.result, got


@pytest.mark.parametrize("engine", ["auto", "arrays"])
def test_batch_equals_single_level_flights(monkeypatch, engine):
    """The compiled loop per flight ("auto") and the numpy batch give each flight its own."""
    torch.set_default_dtype(torch.float64)
    setups = [_setup("case3", 1.0, 3), _setup("case3", 1.0, 4), _setup("case1", 1.0)]
    singles, inputs = zip(*(_captured(s, monkeypatch) for s in setups), strict=True)
    first = inputs[0]
    assert all(i["shear"] is None for i in inputs)
    res = batch_simulate(
        first["model"],
        [i["sas"] for i in inputs],
        np.stack([i["wind_half"] for i in inputs]),
        np.stack([i["x0"] for i in inputs]),
        first["n_steps"],
        first["cfg"],
        wind_left=np.stack([i["wind_left"] for i in inputs]),
        engine=engine,
    )
    for b, single in enumerate(singles):
        np.testing.assert_array_equal(res.t, single.t)
        for name in ("state", "controls", "wind", "accel", "state_dot"):
            diff = np.abs(getattr(res, name)[b] - getattr(single, name)).max()
            assert diff <= (TOL if engine == "arrays" else 0.0), (b, name, diff)
        assert res.refreshes[b] == single.refreshes
    # the flights differ (turbulence seeds, speeds): the comparison is not of one flight
    assert np.abs(res.state[0] - res.state[1]).max() > 1e-4
    assert np.abs(res.state[0] - res.state[2]).max() > 0.1  # case 1 vs 3: measured 0.29 m/s


def test_shear_refused():
    with pytest.raises(ConfigError, match="shear"):
        batch_simulate(None, [], np.zeros((0, 3, 3)), np.zeros((0, 12)), 1, None, shear=abs)


def test_unknown_engine_names_the_key():
    with pytest.raises(ConfigError, match="engine"):
        batch_simulate(None, [], np.zeros((0, 3, 3)), np.zeros((0, 12)), 1, None, engine="gpu")


def test_level_ensemble_flight_zero_is_fly():
    """The ensemble's inputs are fly()'s: its flight 0 is the single simulator's flight, and
    flight 1 (another wind seed) differs from it."""
    from rotorwind.flight.batch_simulate import level_ensemble

    torch.set_default_dtype(torch.float64)
    setup = _setup("case3", 1.0)
    single = run.fly(setup, progress=False).result
    *args, wind_left = level_ensemble(setup, 2)
    res = batch_simulate(*args, wind_left=wind_left)
    assert np.abs(res.state[0] - single.state).max() <= TOL  # measured 2e-17
    assert np.abs(res.wind[0] - single.wind).max() == 0.0
    assert np.abs(res.wind[1] - single.wind).max() > 0.01  # another turbulence draw


PLAN = (
    "case.plan=[{t_s:0.0,speed_mps:30.0,heading_deg:0.0,climb_mps:0.0},"
    "{t_s:0.5,speed_mps:30.0,heading_deg:0.0,climb_mps:0.0},"
    "{t_s:2.5,speed_mps:28.0,heading_deg:0.0,climb_mps:0.0}]"
)


@pytest.mark.parametrize("engine", ["auto", "arrays"])
def test_batch_equals_single_with_a_plan(monkeypatch, engine):
    """A 3 s deceleration plan (moving reference, 13 gain refreshes): the same refreshes and
    the same flight; measured state 2.2e-11, controls 4.0e-12, accel 2.1e-10 (the redesigns
    amplify round-off), within TOL."""
    torch.set_default_dtype(torch.float64)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("simulate", overrides=["case=decel", "case.duration_s=3", PLAN])
    single, got = _captured(run.Setup.from_config(cfg), monkeypatch)
    assert got["shear"] is None and single.refreshes > 5
    res = batch_simulate(
        got["model"],
        [got["sas"]],
        got["wind_half"][None],
        np.asarray(got["x0"], dtype=float)[None],
        got["n_steps"],
        got["cfg"],
        wind_left=got["wind_left"][None],
        engine=engine,
    )
    assert res.refreshes == [single.refreshes]
    for name in ("state", "controls", "accel"):
        assert np.abs(getattr(res, name)[0] - getattr(single, name)).max() <= TOL, name
    assert single.state[-1, 0] < single.state[0, 0] - 0.5  # it did slow down
