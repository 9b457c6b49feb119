"""Issue 14, the batched simulator made cheaper (flight/batch_simulate.py): the in-place RK4
sums are the plain expressions bit for bit, one shared Gamma gives the per-flight law, the
envelope checks still name the flight that left, and a batch of level flights is the single
simulator's flights to round-off (tighter than test_batch_simulate's bound, which also holds
plans with gain redesigns)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from rotorwind.errors import EnvelopeError
from rotorwind.flight import batch_simulate as bs
from rotorwind.flight.run import Setup, fly
from rotorwind.paths import CONF_DIR
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel


@pytest.fixture(scope="module")
def ensemble():
    """Three 0.5 s flights of case 3 (wind seeds case.seed + i), fly()'s inputs."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("simulate", overrides=["case=case3", "case.duration_s=0.5"])
    setup = Setup.from_config(cfg)
    return setup, bs.level_ensemble(setup, 3)


class _Still:
    """A controller stub: no moving reference, no control."""

    def set_time(self, t):
        pass

    def law(self, x):
        return None


def test_in_place_rk4_is_the_plain_expression():
    """The in-place stages and sum are x + dt/6 (k1 + 2 k2 + 2 k3 + k4) bit for bit (a
    nonlinear f with the stage winds, so every stage differs)."""
    rng = np.random.default_rng(0)
    A, x, wm, we = rng.normal(size=(12, 12)), rng.normal(size=(12, 7)), 0.3, -0.2
    out = np.empty_like(x)
    np.testing.assert_array_equal(bs._axpy(x, 0.005, x, out), x + 0.005 * x)

    def f(x, u, w, full):
        return np.tanh(A @ x) + w

    dt = 0.01
    k1 = f(x, None, 0.1, False)
    k2 = f(x + dt / 2 * k1, None, wm, False)
    k3 = f(x + dt / 2 * k2, None, wm, False)
    k4 = f(x + dt * k3, None, we, False)
    plain = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    got = bs._rk4_rest(f, _Still(), 0.0, x, k1, wm, we, dt, out)
    np.testing.assert_array_equal(got, plain)


def test_shared_gain_law_is_the_per_flight_law(ensemble):
    """Copies of one design share Gamma: the (4, 9) product equals the per-flight einsum to
    round-off (measured 2.8e-17 rad); after one flight's redesign the einsum is used."""
    _, (_, sases, *_) = ensemble
    ctl = bs._Controllers(copy.deepcopy(sases))
    assert ctl.shared is not None
    rng = np.random.default_rng(1)
    x = np.asarray(sases[0].x_lin)[:, None] + rng.normal(size=(9, 3)) * 0.1
    x = np.vstack([x, np.zeros((3, 3))])
    per_flight = ctl.u_ref - np.einsum("kib,ib->kb", ctl.gain, x[:9] - ctl.x_ref)
    assert np.abs(ctl.law(x) - per_flight).max() <= 1e-15
    ctl.sases[1].gain = ctl.sases[1].gain * 1.01
    ctl._stack()
    assert ctl.shared is None
    assert np.abs(ctl.law(x)[:, 1] - ctl.law(x)[:, 0]).max() > 1e-6


@pytest.mark.parametrize("engine", ["auto", "arrays"])
@pytest.mark.parametrize(
    ("flight", "component", "value"),
    [(2, 2, np.nan), (1, 3, 1.5), (0, 0, 80.0)],
    ids=["non-finite", "attitude", "airspeed"],
)
def test_envelope_errors_name_the_flight(ensemble, flight, component, value, engine):
    """A bad initial state in one flight (NaN speed, 86 deg roll, 80 m/s forward speed): an
    EnvelopeError naming that flight, from the scalar test's fallback."""
    _, (model, sases, wh, x0, n, sim, wl) = ensemble
    x0 = x0.copy()
    x0[flight, component] = value
    with pytest.raises(EnvelopeError, match=f"flight {flight} of the batch"):
        bs.batch_simulate(model, copy.deepcopy(sases), wh, x0, n, sim, wind_left=wl, engine=engine)


def test_level_batch_is_the_single_flight_to_round_off(ensemble):
    """Flight 0 of the numpy batch is fly()'s flight: measured state 7.6e-19, controls
    3.5e-18, accel 1.8e-15 m/s^2; asserted 1e-14 / 1e-14 / 1e-12 (the compiled engine's is
    fly()'s bit for bit: test_batch_simulate)."""
    setup, (model, sases, wh, x0, n, sim, wl) = ensemble
    single = fly(setup, progress=False).result
    res = bs.batch_simulate(
        model, copy.deepcopy(sases), wh, x0, n, sim, wind_left=wl, engine="arrays"
    )
    assert np.abs(res.state[0] - single.state).max() <= 1e-14
    assert np.abs(res.accel[0] - single.accel).max() <= 1e-12
    assert np.abs(res.controls[0] - single.controls).max() <= 1e-14
    assert np.abs(res.state[1] - single.state).max() > 1e-6  # another wind: not one flight


class _GenericLoads(AnalyticLoads):
    """The same loads under another type: the batch takes the generic (torch) path."""


def test_generic_path_batch_is_the_kernel_batch(ensemble):
    """The generic path (model.evaluate on (B, 12) tensors, its rows scaled in place by the
    RK4 sum) flies the kernel's flights: measured state 1.8e-15, accel 1.8e-14 (0.3 s)."""
    torch.set_default_dtype(torch.float64)
    _, (model, sases, wh, x0, _, sim, wl) = ensemble
    n = 30
    a = bs.batch_simulate(
        model, copy.deepcopy(sases), wh, x0, n, sim, wind_left=wl, engine="arrays"
    )
    generic = VehicleModel(model.params, _GenericLoads(model.params))
    b = bs.batch_simulate(generic, copy.deepcopy(sases), wh, x0, n, sim, wind_left=wl)
    assert np.abs(a.state - b.state).max() <= 1e-12
    assert np.abs(a.accel - b.accel).max() <= 1e-11
    assert np.abs(a.state[:, -1] - x0).max() > 1e-4  # the flights moved
