"""The EKF's parallel solver (Newton waveform relaxation) against the sequential reference.

Both integrate Eq. (35) with the same RK4 steps and refresh the gains at the same samples;
the parallel one only changes the order of the work, so the results agree to round-off.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml, turbulent_flight

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter
from rotorwind.estimation.nn_model import network_model
from rotorwind.flight.sensors import PAPER_STATE_SIGMA
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle

TOL_MPS = 1e-9


def _flight(duration, seed):
    """A noisy flight in a turbulent 3-D wind (paper sensors)."""
    return turbulent_flight(duration, seed)


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


@pytest.fixture(scope="module")
def noisy():
    return _flight(2.0, seed=5)  # s: >= 20 refreshes on noisy rates with no noise floor


def _both(model, logs, **cfg):
    """(sequential, parallel) estimates of the logs, one batch each.  The paper's refresh rule
    (no noise floor) unless cfg says otherwise: it refreshes every few samples on noisy rates,
    the hardest case for the parallel solver's refresh bookkeeping."""
    batch = stack_logs(logs, "state", "state")
    cfg = {"refresh_noise_floor": 0.0, **cfg}
    out = []
    for solver in ("sequential", "parallel"):
        est = KalmanBucyFilter(
            model, EKFConfig(state_sigma=PAPER_STATE_SIGMA, solver=solver, **cfg)
        )
        out.append(est.estimate_batch(batch))
    return out


def _assert_same(seq, par, var_rtol=1e-9):
    for s, p in zip(seq, par, strict=True):
        assert np.abs(p.wind - s.wind).max() < TOL_MPS
        assert p.diagnostics["refreshes"] == s.diagnostics["refreshes"]
        assert np.allclose(p.extra["wind_var"], s.extra["wind_var"], rtol=var_rtol, atol=1e-12)
        inn_s, inn_p = s.diagnostics["innovation_rms"], p.diagnostics["innovation_rms"]
        assert inn_p == pytest.approx(inn_s, rel=1e-10)
        assert np.array_equal(p.covered, s.covered)


def test_parallel_equals_sequential_noisy_flight(model, noisy):
    (seq,), (par,) = _both(model, noisy)
    assert seq.diagnostics["refreshes"] > 20  # the refreshes are part of what is compared
    _assert_same([seq], [par])
    assert par.diagnostics["solver"] == "parallel" and par.diagnostics["sweeps"] > 0


def test_parallel_equals_sequential_through_dropout(model, noisy):
    # 1.2 s (was 2 s with window 150): the same 0.6 s gap, now across a window boundary (75)
    log = copy.deepcopy(noisy.slice(0.0, 1.2))
    gap = (log.t > 0.3) & (log.t < 0.9)
    log.state[gap] = np.nan
    log.state[np.flatnonzero(log.t > 1.0)[0]] = np.nan  # and a single lost sample
    seq, par = _both(model, log, window=75)
    _assert_same(seq, par)
    assert not par[0].covered[gap].any()


def test_long_dropout_steps_on_sequentially(model, noisy):
    """With no measurement for the last 1.5 s (0.5-2 s) the prediction runs far from any
    linearisation; the solver then takes sequential steps where the sweeps stall, with the
    same result.

    Out there the Riccati problem is stiff (closed-loop eigenvalues down to -4e3 s^-1) and
    scipy's solution leaves a residual that a Newton step moves P by 1e-4 (relative): the
    parallel solver's Newton-refined P is the more accurate one.  The gain is unused in the
    gap, so the wind agrees to round-off; the wind variance only to the solver's accuracy."""
    log = copy.deepcopy(noisy)
    log.state[log.t > 0.5] = np.nan
    seq, par = _both(model, log)
    _assert_same(seq, par, var_rtol=1e-3)
    assert par[0].diagnostics["direct_steps"] > 0


@pytest.fixture(scope="module")
def half_second(model, noisy):
    """The first 0.5 s and its sequential estimate (44 refreshes), computed once: the window
    only changes the parallel solver's work, so the three window sizes share this reference."""
    log = noisy.slice(0.0, 0.5)
    batch = stack_logs(log, "state", "state")
    cfg = EKFConfig(state_sigma=PAPER_STATE_SIGMA, solver="sequential", refresh_noise_floor=0.0)
    return batch, KalmanBucyFilter(model, cfg).estimate_batch(batch)


@pytest.mark.xdist_group("ekf_parallel_half_second")  # one worker builds the shared reference
@pytest.mark.parametrize("window", [1, 7, 10_000])
def test_window_size_does_not_change_the_result(model, half_second, window):
    batch, seq = half_second
    cfg = EKFConfig(
        state_sigma=PAPER_STATE_SIGMA, solver="parallel", refresh_noise_floor=0.0, window=window
    )
    par = KalmanBucyFilter(model, cfg).estimate_batch(batch)
    assert seq[0].diagnostics["refreshes"] > 20
    _assert_same(seq, par)


def test_batched_flights_refresh_on_their_own(model, noisy):
    other = copy.deepcopy(noisy)
    other.state = other.state + 0.02 * np.random.default_rng(2).standard_normal(other.state.shape)
    # 0.5 s each (was 1 s): 44 and 48 refreshes (measured), still each flight its own count
    logs = [noisy.slice(0.0, 0.5), other.slice(0.0, 0.5)]
    seq, par = _both(model, logs)
    _assert_same(seq, par)
    assert seq[0].diagnostics["refreshes"] != seq[1].diagnostics["refreshes"]


@pytest.mark.parametrize(
    ("cfg", "duration"),
    [  # s: long enough for many refreshes (0.5 s: 44 and 22 measured; the floor needs 1.5 s)
        ({"wind_model": "gauss_markov", "gauss_markov_time": 2.0}, 0.5),
        ({"measurement_intensity": "sigma2", "refresh_threshold": 0.02}, 0.5),
        ({"refresh_noise_floor": 3.0}, 1.5),
    ],
)
def test_parallel_equals_sequential_other_settings(model, noisy, cfg, duration):
    seq, par = _both(model, noisy.slice(0.0, duration), **cfg)
    assert seq[0].diagnostics["refreshes"] > 1  # the refresh bookkeeping is compared too
    _assert_same(seq, par)


def test_noise_floor_sets_the_refresh_references(model, noisy):
    """Rates: the paper's 5 % of 0.01 V_f / D is ~0.3 rate sigma; the floor lifts the rate
    references to floor * sigma / threshold and leaves the larger ones (velocities, angles,
    wind) alone.  On noisy data it cuts the refreshes and barely moves the estimate."""
    x0 = torch.as_tensor(noisy.state[0])
    u0 = torch.as_tensor(noisy.controls[0])
    scales = {}
    for floor in (0.0, 3.0):
        cfg = EKFConfig(state_sigma=PAPER_STATE_SIGMA, refresh_noise_floor=floor)
        scales[floor] = KalmanBucyFilter(model, cfg)._scales(x0, u0)
    assert np.allclose(scales[3.0][6:9], 3.0 * 0.03 / 0.05)
    assert np.array_equal(scales[3.0][:6], scales[0.0][:6])
    assert np.array_equal(scales[3.0][9:], scales[0.0][9:])
    assert scales[0.0][6] * 0.05 < 0.03  # the paper's rule refreshes on rate noise
    batch = stack_logs(noisy.slice(0.0, 2.0), "state", "state")
    est = {
        floor: KalmanBucyFilter(
            model, EKFConfig(state_sigma=PAPER_STATE_SIGMA, refresh_noise_floor=floor)
        ).estimate_batch(batch)[0]
        for floor in (0.0, 3.0)
    }
    assert est[3.0].diagnostics["refreshes"] < est[0.0].diagnostics["refreshes"] / 5
    diff = est[3.0].wind - est[0.0].wind
    assert np.sqrt(np.mean(diff**2)) < 0.05 * est[0.0].wind.std(0).max()  # << the noise


def test_central_differences_agree_to_their_round_off(model, noisy):
    """Centred differences (step 1e-6) turn round-off in the state into Jacobian noise of
    ~eps |f| / h ~ 1e-9 relative; the two solvers' states differ at round-off, so their
    gains, and winds, agree to that level rather than to 1e-9 m/s."""
    # 0.5 s (was 1.5 s): ~44 refreshes, each a centred-difference Jacobian of both solvers
    seq, par = _both(model, noisy.slice(0.0, 0.5), jacobian="central_difference")
    assert np.abs(par[0].wind - seq[0].wind).max() < 1e-7
    assert par[0].diagnostics["refreshes"] == seq[0].diagnostics["refreshes"]


def test_envelope_counts_match(noisy):
    """Each stage point and refresh Jacobian of the final trajectory counts once, as in the
    sequential filter, however often the sweeps evaluated it."""
    params = default_vehicle()
    coefs = AnalyticCoefficientSet(params)
    log = noisy.slice(0.0, 0.5)  # 0.5 s (was 1.5 s): 51 samples, half of them outside the box
    probe = network_model(params, coefs)
    with torch.no_grad():
        aux = probe.evaluate(
            torch.as_tensor(log.state_true), torch.as_tensor(log.controls), torch.zeros(3)
        )[2]
    # A box that half the flight leaves, so the counts are not trivially zero.
    coefs.box = {
        "alpha": (float(aux["alpha"].median()), np.pi / 2),
        "k": (0.0, 2.0),
        "gamma": (-0.5, float(aux["gamma"].median())),
    }
    counts = {}
    for solver in ("sequential", "parallel"):
        model = network_model(params, coefs)
        est = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA, solver=solver))
        with pytest.warns(RuntimeWarning, match="outside the training box"):
            (e,) = est.estimate_batch(stack_logs(log, "state", "state"))
        counts[solver] = (e.diagnostics["envelope_outside"], model.loads.envelope.total)
    assert counts["sequential"][0]["alpha"] > 0 and counts["sequential"][0]["gamma"] > 0
    assert counts["parallel"] == counts["sequential"]


def test_solver_config():
    cfg = conf_yaml("estimator/ekf.yaml")
    parsed = EKFConfig.from_config(cfg, PAPER_STATE_SIGMA)
    assert parsed.solver == "parallel"
    assert parsed.window == cfg["window_samples"] and parsed.tol == cfg["tol"]
    assert EKFConfig(state_sigma=PAPER_STATE_SIGMA).solver == "parallel"
    with pytest.raises(ConfigError, match="estimator.solver"):
        EKFConfig.from_config({**cfg, "solver": "rk45"}, PAPER_STATE_SIGMA)
    with pytest.raises(ConfigError, match="estimator.window_samples"):
        EKFConfig.from_config({**cfg, "window_samples": 0}, PAPER_STATE_SIGMA)
    with pytest.raises(ConfigError, match="estimator.tol"):
        EKFConfig.from_config({**cfg, "tol": -1.0}, PAPER_STATE_SIGMA)
    with pytest.raises(ConfigError, match="estimator.refresh_noise_floor"):
        EKFConfig.from_config({**cfg, "refresh_noise_floor": -3.0}, PAPER_STATE_SIGMA)
    assert parsed.refresh_noise_floor == cfg["refresh_noise_floor"] == 3.0


@pytest.mark.parametrize("drift", [0.0, 3e-3, 2e-2])  # none; 11, gaps > band; 329
def test_refresh_nodes_equal_the_sample_by_sample_rule(drift):
    """The parallel solver's refresh finder (scan to the first, band test after it) against the
    sequential filter's test applied sample by sample, with the reference reset at each one."""
    from rotorwind.estimation.ekf_refresh import _refresh_nodes

    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(0.0, drift, (1200, 12)), 0) + rng.normal(0.0, 0.005, (1200, 12))
    lin, scales = np.zeros(12), 0.5 + np.abs(rng.normal(1.0, 0.3, 12))
    ref, point = [], lin
    for k, p in enumerate(pts):
        if np.max(np.abs(p - point) / scales) > 0.05:
            ref.append(k)
            point = p
    assert _refresh_nodes(pts, lin, scales, 0.05) == ref
    assert (len(ref) == 0) == (drift == 0.0)  # none without drift (noise <= 0.02 / 0.5 = 0.04)
