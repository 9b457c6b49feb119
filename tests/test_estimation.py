"""Estimators: autograd pieces, closed forms, recovery of a steady wind, batching, bad input.

The model-level tests run over the analytic coefficient set (the same interface as the
networks, without surrogate error), so they test the estimators and nothing else.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError, LogFormatError
from rotorwind.estimation.base import WindEstimate, stack_logs
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter, kalman_bucy_gain
from rotorwind.estimation.nn_model import network_model, wind_jacobian
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.flight.log import FlightLog
from rotorwind.flight.sensors import PAPER_STATE_SIGMA
from rotorwind.surrogate.coefficient_set import (
    AnalyticCoefficientSet,
    OperatingPoint,
    reference_point,
)
from rotorwind.vehicle.params import default_vehicle

WIND = (1.0, 1.0, -1.0)


@pytest.fixture(scope="module")
def params():
    return default_vehicle()


@pytest.fixture(scope="module")
def model(params):
    return network_model(params, AnalyticCoefficientSet(params))


@pytest.fixture(scope="module")
def steady_log():
    """12 s in a steady 3-D wind (trimmed in it), noise-free sensors."""
    return short_flight(12.0, {"mean_mps": list(WIND)}, noise=False)


@pytest.fixture(scope="module")
def exact_model(params, steady_log):
    """Analytic coefficients with the flight's own trim controls as reference: the force model
    is then exact, so the recovery test measures the estimators, not the constant control
    derivatives (whose bias the evaluation reports)."""
    op = reference_point(params)
    op = OperatingPoint(op.speed, op.altitude, op.alpha, op.gamma, tuple(steady_log.controls[0]))
    return network_model(params, AnalyticCoefficientSet(params, op))


@pytest.fixture(scope="module")
def noisy_short():
    return short_flight(2.0, {"mean_mps": list(WIND)}, noise=True, seed=3)


def test_specific_force_gradcheck(model, steady_log):
    x = torch.as_tensor(steady_log.state_true[::300])
    u = torch.as_tensor(steady_log.controls[::300])
    w = torch.as_tensor(steady_log.wind_true[::300]).clone().requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda ww: model.specific_force(x, u, ww), (w,), eps=1e-6, atol=1e-6, rtol=1e-5
    )


def test_vt_vjp_equals_finite_difference_jacobian(model, steady_log):
    est = VariationalEstimator(model, VTConfig())
    x = torch.as_tensor(steady_log.state_true[100])
    u = torch.as_tensor(steady_log.controls[100])
    z = torch.as_tensor(steady_log.accel_true[100]) + 0.1
    w0 = torch.tensor([0.3, -0.2, -0.5], dtype=torch.float64)
    G, M, r = est._gradient(x, u, z, w0, need_jacobian=True)
    h = 1e-6
    J = torch.stack(
        [
            (model.specific_force(x, u, w0 + h * e) - model.specific_force(x, u, w0 - h * e))
            / (2 * h)
            for e in torch.eye(3, dtype=torch.float64)
        ],
        -1,
    )
    expected = J.T @ (r / 0.05**2)
    assert torch.allclose(G, expected, rtol=1e-6, atol=1e-6)
    assert torch.allclose(M, -(J.T @ J) / 0.05**2, rtol=1e-6, atol=1e-6)
    _, J2 = wind_jacobian(model, x, u, w0)
    assert torch.allclose(J2, J, rtol=1e-6, atol=1e-8)


@pytest.mark.parametrize("a", [-2.0, 0.0, 1.5])
def test_kalman_bucy_scalar_closed_form(a):
    q, r = 0.7, 0.2
    K, P = kalman_bucy_gain(np.array([[a]]), np.array([[1.0]]), np.array([[q]]), np.array([[r]]))
    assert K[0, 0] == pytest.approx(a + np.sqrt(a * a + q / r), rel=1e-12)
    assert P[0, 0] == pytest.approx(r * (a + np.sqrt(a * a + q / r)), rel=1e-12)


def test_ekf_jacobians_autograd_match_central_differences(model, steady_log):
    x = torch.as_tensor(steady_log.state_true[200])
    u = torch.as_tensor(steady_log.controls[200])
    w = torch.tensor(WIND, dtype=torch.float64)
    ad = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA))
    fd = KalmanBucyFilter(
        model, EKFConfig(state_sigma=PAPER_STATE_SIGMA, jacobian="central_difference")
    )
    (A1, H1), (A2, H2) = ad._jacobians(x, u, w), fd._jacobians(x, u, w)
    assert np.allclose(A1, A2, rtol=1e-5, atol=1e-6)
    assert np.allclose(H1, H2, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["vt", "ekf"])
def test_steady_wind_recovered(kind, exact_model, steady_log):
    """Noise-free, exact force model: the late mean recovers the wind to a few times the
    measured error (VT 1.05e-5 m/s, EKF 8.7e-4 m/s on v_g; 2026-12-16, scheduled model)."""
    if kind == "vt":
        est = VariationalEstimator(exact_model, VTConfig())
        batch = stack_logs(steady_log, "state_true", "accel")
    else:
        est = KalmanBucyFilter(exact_model, EKFConfig(state_sigma=PAPER_STATE_SIGMA))
        batch = stack_logs(steady_log, "state", "state")
    (e,) = est.estimate_batch(batch)
    late = e.t >= 9.0
    mean = e.wind[late].mean(0)
    tol = {"vt": 5e-5, "ekf": 3e-3}[kind]  # m/s, ~4x the measured errors above
    assert np.all(np.abs(mean - np.array(WIND)) <= tol), mean - np.array(WIND)


@pytest.mark.parametrize("metric", ["gradient", "gauss_newton"])
@pytest.mark.parametrize("costate", ["literal", "leaky", "algebraic"])
def test_vt_parallel_equals_sequential(model, noisy_short, metric, costate):
    # 0.5 s (51 samples, was 1 s): still longer than the window, so the sweeps hand over
    batch = stack_logs(noisy_short.slice(0, 0.5), "state_true", "accel")
    kw = {"metric": metric, "costate": costate}
    par = VariationalEstimator(model, VTConfig(window=37, **kw)).estimate_batch(batch)[0]
    seq = VariationalEstimator(model, VTConfig(solver="sequential", **kw)).estimate_batch(batch)
    assert np.abs(par.wind - seq[0].wind).max() < 1e-9


@pytest.mark.parametrize("kind", ["vt", "ekf"])
def test_batched_equals_one_by_one(kind, model, noisy_short):
    other = copy.deepcopy(noisy_short)
    rng = np.random.default_rng(9)
    other.accel = other.accel + 0.05 * rng.standard_normal(other.accel.shape)
    other.state = other.state + 0.01 * rng.standard_normal(other.state.shape)
    if kind == "vt":
        est, fields = VariationalEstimator(model, VTConfig()), ("state_true", "accel")
    else:
        est = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA))
        fields = ("state", "state")
    both = est.estimate_batch(stack_logs([noisy_short, other], *fields))
    for log, b in zip((noisy_short, other), both, strict=True):
        (single,) = est.estimate_batch(stack_logs(log, *fields))
        assert np.abs(single.wind - b.wind).max() < 1e-10


def test_dropout_vt_holds_and_ekf_predicts(model, noisy_short):
    log = copy.deepcopy(noisy_short)
    gap = (log.t > 0.8) & (log.t < 1.2)
    log.accel[gap] = np.nan
    log.state[gap] = np.nan
    (vt,) = VariationalEstimator(model, VTConfig()).estimate_batch(
        stack_logs(log, "state", "accel")
    )
    idx = np.flatnonzero(gap)
    assert not vt.covered[gap].any() and vt.covered[~gap].all()
    held = vt.wind[idx[0] : idx[-1] + 2]
    assert np.all(held == held[0])  # frozen through the gap
    (ekf,) = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA)).estimate_batch(
        stack_logs(log, "state", "state")
    )
    assert np.isfinite(ekf.wind).all() and not ekf.covered[gap].any()


def test_bad_logs_rejected(noisy_short):
    log = copy.deepcopy(noisy_short)
    log.t = log.t.copy()
    log.t[5], log.t[6] = log.t[6], log.t[5]
    with pytest.raises(LogFormatError, match="strictly increasing"):
        stack_logs(log, "state", "accel")
    bare = FlightLog(
        t=noisy_short.t,
        state=noisy_short.state,
        accel=noisy_short.accel,
        controls=noisy_short.controls,
    )
    with pytest.raises(LogFormatError, match="state_true"):
        stack_logs(bare, "state_true", "accel")
    uneven = copy.deepcopy(noisy_short)
    uneven.t = uneven.t.copy()
    uneven.t[10:] += 0.003
    with pytest.raises(LogFormatError, match="non-uniform sampling at row 10"):
        stack_logs(uneven, "state", "accel")


def test_estimate_round_trip(tmp_path, model, noisy_short):
    (e,) = VariationalEstimator(model, VTConfig()).estimate_batch(
        stack_logs(noisy_short, "state_true", "accel")
    )
    path = e.save(tmp_path / "est.npz")
    back = WindEstimate.load(path)
    assert np.array_equal(back.wind, e.wind) and np.array_equal(back.t, e.t)
    assert back.config == e.config and back.estimator == "vt"


def test_bad_estimator_config_names_key():
    cfg = conf_yaml("estimator/vt.yaml")
    cfg.update(accel_sigma_mps2=0.05, use_true_state=True, costate="damped")
    with pytest.raises(ConfigError, match="estimator.costate"):
        VTConfig.from_config(cfg)
    cfg.update(costate="leaky", a_max_mps2=-1.0)
    with pytest.raises(ConfigError, match="estimator.a_max_mps2"):
        VTConfig.from_config(cfg)
