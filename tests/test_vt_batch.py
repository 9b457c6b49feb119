"""The batched VT (sequential solver over many flights, issue 14): flights do not interact, so
a batch gives each flight's own solution; the zero-wind metric pass in chunks of time gives
the one-chunk values; residuals are those of the per-step recursion."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from flight_fixtures import short_flight

from rotorwind.estimation.base import hold_last, stack_logs
from rotorwind.estimation.nn_model import network_model
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture(scope="module")
def estimator():
    params = default_vehicle()
    model = network_model(params, AnalyticCoefficientSet(params))
    return VariationalEstimator(model, VTConfig(solver="sequential"))


@pytest.fixture(scope="module")
def logs():
    """Three 0.5 s flights in different winds (51 samples each: the per-step recursion, the
    batch's independence and the chunking are what is compared, not the wind reached)."""
    winds = ([1.0, 1.0, -1.0], [-2.0, 0.5, 0.0], [0.0, -1.5, 0.5])
    return [
        short_flight(0.5, {"mean_mps": w}, noise=True, seed=s) for s, w in enumerate(winds, start=4)
    ]


@pytest.fixture(scope="module")
def batch(estimator, logs):
    """The three flights in one batch of the sequential solver (shared by two tests)."""
    return estimator.estimate_batch(stack_logs(logs, "state_true", "accel"))


SHARED_BATCH = pytest.mark.xdist_group("vt_batch_shared")  # one worker builds `batch`


@SHARED_BATCH
def test_batch_gives_each_flights_own_solution(estimator, logs, batch):
    for log, est in zip(logs, batch, strict=True):
        own = estimator.estimate_batch(stack_logs(log, "state_true", "accel"))[0]
        # measured <= 2.8e-17 m/s and rms equal (BLAS blocking depends on the batch size)
        np.testing.assert_allclose(est.wind, own.wind, rtol=0, atol=1e-12)
        rms = est.diagnostics["residual_rms_mps2"]
        assert rms == pytest.approx(own.diagnostics["residual_rms_mps2"], rel=1e-12)
    assert np.abs(batch[0].wind - batch[1].wind).max() > 0.1  # the flights differ


@pytest.mark.parametrize("samples", [1, 7, 250])
def test_metric_pass_in_chunks_equals_one_chunk(estimator, logs, samples):
    b = stack_logs(logs, "state_true", "accel")
    x, u, z = (hold_last(v, b.valid) for v in (b.state, b.controls, b.meas))
    whole = estimator._preconditioner_chunked(x, u, z, samples=10**9)
    parts = estimator._preconditioner_chunked(x, u, z, samples=samples)
    for a, c in zip(whole, parts, strict=True):
        assert a.shape == c.shape
        # measured <= 1.3e-16 of the largest value (1-sample chunks), 0 for 7 and 250
        np.testing.assert_allclose(c.numpy(), a.numpy(), rtol=1e-13, atol=1e-13)


@SHARED_BATCH
def test_batch_equals_the_parallel_solver_of_each_flight(estimator, logs, batch):
    """An independent path: the parallel solver (window sweeps, no per-step loop) converged
    tightly on each flight alone gives the batched sequential wind to well within 1e-9 m/s."""
    parallel = VariationalEstimator(estimator.model, VTConfig(solver="parallel", tol=1e-13))
    for log, est in zip(logs, batch, strict=True):
        own = parallel.estimate_batch(stack_logs(log, "state_true", "accel"))[0]
        # measured <= 2.8e-16 m/s (5-7 sweeps), residual rms to 8.9e-15 relative
        np.testing.assert_allclose(est.wind, own.wind, rtol=0, atol=1e-12)
        rms = est.diagnostics["residual_rms_mps2"]
        assert rms == pytest.approx(own.diagnostics["residual_rms_mps2"], rel=1e-12)


@pytest.fixture(scope="module")
def copies(logs):
    """Three noisy copies of one flight: same true state and controls, own accelerometer."""
    rng = np.random.default_rng(0)
    base = logs[0]
    return [
        dataclasses.replace(base, accel=base.accel + 0.05 * rng.standard_normal(base.accel.shape))
        for _ in range(3)
    ]


def test_metric_of_copies_computed_once_equals_every_flights_own(estimator, copies):
    b = stack_logs(copies, "state_true", "accel")
    x, u = (hold_last(v, b.valid) for v in (b.state, b.controls))
    once = estimator._preconditioner_chunked(x, u)  # flight 0's, expanded
    full = estimator._preconditioner(x, u)  # every flight's own
    for a, c in zip(full, once, strict=True):
        # measured 0 (equal), asserted to round-off: the chunking may differ
        np.testing.assert_allclose(c.numpy(), a.numpy(), rtol=1e-13, atol=1e-13)
    batch = estimator.estimate_batch(b)
    for log, est in zip(copies, batch, strict=True):
        own = estimator.estimate_batch(stack_logs(log, "state_true", "accel"))[0]
        # measured <= 1.1e-16 m/s
        np.testing.assert_allclose(est.wind, own.wind, rtol=0, atol=1e-12)
    assert np.abs(batch[0].wind - batch[1].wind).max() > 1e-3  # the noise differs: 0.018


def test_ab_summary_rates_and_ratios():
    """`vt_batch_ab`'s summary: medians, their ratio and flight-steps per second."""
    from rotorwind.evaluation.vt_batch_ab import _summary

    times = {
        "old": {"wall": [4.0, 2.0, 3.0], "cpu": [2.0, 2.0, 2.0]},
        "new": {"wall": [1.0, 2.0, 1.5], "cpu": [1.0, 1.0, 1.0]},
    }
    winds = {"old": np.zeros((2, 3, 3)), "new": np.full((2, 3, 3), 1e-6)}
    out = _summary(times, winds, 600)
    assert out["median_ratio_new_over_old_wall"] == pytest.approx(0.5)
    assert out["median_ratio_new_over_old_cpu"] == pytest.approx(0.5)
    assert out["old_flight_steps_per_wall_s"] == pytest.approx(200.0)
    assert out["new_flight_steps_per_cpu_s"] == pytest.approx(600.0)
    assert out["max_wind_difference_mps"] == pytest.approx(1e-6)
