"""The VT's parallel solver (issue 14): the relinearised sliding window gives the sequential
recursion's answer for every window length, through a dropout, in a handful of sweeps; the
float recursion of one flight equals the batched numpy one."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
from flight_fixtures import conf_yaml, short_flight

from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.nn_model import network_model
from rotorwind.estimation.vt import VariationalEstimator, VTConfig, _recursion_one
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    # the shipped networks: both solvers through the compiled model (the analytic set's torch
    # sequential reference took 15 s; test_estimation.py keeps the torch path's solvers)
    return network_model(params, load_coefficient_set(None, params))


@pytest.fixture(scope="module")
def gappy():
    """2 s, noisy, every measurement NaN for 0.8-1.0 s."""
    log = copy.deepcopy(short_flight(2.0, {"mean_mps": [1.0, 1.0, -1.0]}, noise=True, seed=3))
    gap = (log.t > 0.8) & (log.t < 1.0)
    log.accel[gap] = np.nan
    log.state_true[gap] = np.nan
    return stack_logs(log, "state_true", "accel")


@pytest.fixture(scope="module")
def sequential(model, gappy):
    out = {}
    for metric in ("gradient", "gauss_newton"):
        est = VariationalEstimator(model, VTConfig(solver="sequential", metric=metric))
        out[metric] = est.estimate_batch(gappy)[0].wind
    return out


@pytest.mark.xdist_group("vt_solver_sequential")  # one worker builds the `sequential` reference
@pytest.mark.parametrize("metric", ["gradient", "gauss_newton"])
@pytest.mark.parametrize("window", [7, 37, 400])
def test_parallel_equals_sequential_through_a_dropout(model, gappy, sequential, metric, window):
    """Windows shorter than the gap, a few refills, and one over the whole flight: the same
    wind as the sequential recursion (measured max difference 4e-15 to 4e-14 m/s)."""
    est = VariationalEstimator(model, VTConfig(window=window, metric=metric))
    (e,) = est.estimate_batch(gappy)
    assert np.abs(e.wind - sequential[metric]).max() < 1e-9
    # at most once after its first sweep (and at entry for the gradient metric, which has no
    # zero-wind linearisation to start from); short windows commit some samples before that
    per = e.diagnostics["linearisations_per_sample"]
    assert 0.5 < per <= (1.0 if metric == "gauss_newton" else 2.0) + 1e-12


def test_whole_flight_window_converges_in_a_few_sweeps(model, gappy):
    """Relinearised after one sweep, the window converges as a whole: measured 7 sweeps for
    the 201 samples (the old entry-only linearisation: one sweep per ~85 samples of case 3)."""
    (e,) = VariationalEstimator(model, VTConfig()).estimate_batch(gappy)
    assert e.diagnostics["sweeps"] <= 10


def test_shipped_tolerance_stays_near_the_tight_solution(model, gappy):
    """The shipped VT (conf/estimator/vt.yaml: its tol_mps, window, metric, co-state) against
    the sequential recursion, which needs no tolerance: within 1e-6 m/s (measured 4.9e-10 m/s
    on this flight; case 3 against the old solver at tol 1e-11: 5.4e-10 m/s)."""
    cfg = conf_yaml("estimator/vt.yaml")
    cfg.update(accel_sigma_mps2=0.05, use_true_state=True)
    shipped = VTConfig.from_config(cfg)
    seq = dataclasses.replace(shipped, solver="sequential")
    (par,) = VariationalEstimator(model, shipped).estimate_batch(gappy)
    (ref,) = VariationalEstimator(model, seq).estimate_batch(gappy)
    assert par.diagnostics["solver"] == "parallel"
    assert np.abs(par.wind - ref.wind).max() < 1e-6


def test_float_recursion_equals_numpy_recursion():
    """`_recursion_one` (Python floats, c + B w form) against the batched numpy recursion on
    random linearisations with invalid samples (measured max difference 1e-16)."""
    rng = np.random.default_rng(4)
    n = 300
    G = rng.normal(size=(1, n, 3))
    M = -np.abs(rng.normal(size=(1, n, 3, 3)))
    w_bar = 0.3 * rng.normal(size=(1, n, 3))
    ok = rng.random((1, n, 1)) > 0.1
    lam, w = rng.normal(size=(1, 3)), rng.normal(size=(1, 3))
    args = (0.84, 0.01, 0.01, 1.0)
    one = _recursion_one(G[0], M[0], w_bar[0], ok[0, :, 0], lam[0], w[0], *args)
    ref_args = (np.repeat(a, 2, 0) for a in (G, M, w_bar, ok, lam, w))
    batched = VariationalEstimator._recursion(*ref_args, *args)  # B = 2: the numpy path
    for a, b in zip(one, batched, strict=True):
        assert np.abs(a[0] - b[0]).max() < 1e-12


def test_ab_loads_an_older_vt_file():
    """`profiling --ab-vt` runs a vt.py from git history beside this one: loaded from a file
    as a module of its own (here this very file), with its relative imports."""
    from rotorwind.estimation import vt
    from rotorwind.evaluation.profiling import _old_vt_module

    old = _old_vt_module(vt.__file__)
    assert old.VariationalEstimator is not VariationalEstimator
    assert old.VTConfig().window == VTConfig().window
