"""The compiled network accelerometer model of the batched VT (`estimation/vt_kernel.py`,
issue 14): its g and wind Jacobian are autograd's through the torch model, its tanh is
numpy's, and the batched VT through it is the torch sequential solver's, dropouts, both
metrics, shared and per-flight metric passes and the out-of-box counts included."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import hold_last, stack_logs
from rotorwind.estimation.nn_model import network_model, wind_jacobian
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.estimation.vt_kernel import (
    NetworkKernel,
    held_time_major,
    same_flights,
    tanh_inplace,
)
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle

pytest.importorskip("numba")  # a dependency (pyproject); the VT falls back without it


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


def _states(n: int, seed: int = 0):
    """n states over the envelope: 0-45 m/s in any direction (hover and steep descent
    included), attitudes to +-0.5 rad, rates, controls near trim, winds to +-5 m/s."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 12))
    speed = rng.uniform(0.0, 45.0, n)
    direction = rng.normal(size=(n, 3))
    direction[: n // 4, 2] *= 4.0  # a quarter mostly vertical (climb, descent)
    x[:, :3] = speed[:, None] * direction / np.linalg.norm(direction, axis=1, keepdims=True)
    x[:, 3:6] = rng.uniform(-0.5, 0.5, (n, 3))
    x[:, 6:9] = rng.normal(0.0, 0.3, (n, 3))
    u = np.array([0.0, 0.02, 0.2, 0.0]) + rng.normal(0.0, 0.03, (n, 4))
    w = rng.uniform(-5.0, 5.0, (n, 3))
    x[-1, :3], w[-1] = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)  # no flow at all: _direction's guard
    return x, u, w


def test_tanh_equals_numpy():
    x = np.concatenate([np.linspace(-30, 30, 20001), np.logspace(-12, 1.5, 2000)])
    x = np.concatenate([x, -x])
    got = x.copy()
    tanh_inplace(got)
    ref = np.tanh(x)
    # measured 4.5e-16 relative (the expm1 form of Cephes' exp; 2.2e-16 for Cephes' tanh)
    assert np.max(np.abs(got - ref) / np.maximum(np.abs(ref), 1e-300)) < 1e-15


def test_held_time_major_is_hold_last_transposed():
    rng = np.random.default_rng(2)
    v = rng.normal(size=(4, 9, 3))
    valid = np.ones((4, 9), dtype=bool)
    valid[0, :3] = False  # invalid start
    valid[1, 4:7] = False  # a gap
    valid[2] = False  # never valid
    valid[3, -2:] = False  # invalid end
    v[~valid] = np.nan
    v[3, 1, 2], v[0, 1, 0] = np.inf, -np.inf  # held as nan_to_num makes them (hold_last's end)
    ref = hold_last(torch.from_numpy(v), torch.from_numpy(valid)).numpy()
    assert np.array_equal(held_time_major(v, valid), ref.transpose(1, 0, 2))
    assert np.isfinite(ref).all() and ref[3, 1, 2] == np.finfo(float).max


def test_same_flights_finds_any_difference():
    a = np.ones((5, 4, 3))
    assert same_flights(a) and same_flights(a[:, :1].copy())
    a[4, 3, 2] = 1.0 + 1e-15  # the last entry of the last flight
    assert not same_flights(a)


def test_force_and_jacobian_equal_autograd(model):
    x, u, w = _states(400)
    kernel = NetworkKernel.for_model(model)
    g, J, counts = kernel.jacobian(x, u, w)
    gt, Jt = wind_jacobian(model, *(torch.from_numpy(a) for a in (x, u, w)))
    # relative to each sample's scale: at zero flow (the last sample) J is ~3e4 1/s (the
    # 1e-6 m/s regularisation of |v_h|); measured 1.4e-14 m/s^2 (g) and 1.2e-15 1/s (J) on
    # 200 samples of a flight's states, 2e-13 relative at zero flow
    scale = np.maximum(1.0, np.abs(Jt.numpy()).max((1, 2)))
    assert np.abs(g - gt.detach().numpy()).max() < 1e-11
    assert (np.abs(J - Jt.numpy()).max((1, 2)) / scale).max() < 1e-11
    assert np.abs(J).max() > 0.1  # not a vacuous comparison
    env = copy.copy(model.loads.envelope)
    env.reset()
    env.update(*_box_inputs(model, x, u, w))
    assert counts.tolist() == [env.outside[k] for k in ("alpha", "k", "gamma")]
    assert counts.sum() > 0  # the sample set leaves the box somewhere


def _box_inputs(model, x, u, w):
    """(alpha, k, gamma) the torch model feeds its networks at these samples."""
    from rotorwind.vehicle.dynamics import VehicleModel

    seen = {}

    class Spy:
        force_only = True

        def __call__(self, *a, **kw):
            loads, aux = model.loads(*a, **kw)
            seen.update(aux)
            return loads, aux

    with torch.no_grad():
        VehicleModel(model.params, Spy()).specific_force(*(torch.from_numpy(v) for v in (x, u, w)))
    return seen["alpha"], seen["k"], seen["gamma"]


def test_kernel_only_for_models_it_reproduces(model):
    params = default_vehicle()
    assert NetworkKernel.for_model(network_model(params, AnalyticCoefficientSet(params))) is None
    assert NetworkKernel.for_model(model) is NetworkKernel.for_model(model)  # memoised


@pytest.fixture(scope="module")
def batch():
    """Three noisy 0.6 s flights, one with every measurement NaN for 0.2-0.3 s."""
    winds = ([1.0, 1.0, -1.0], [-2.0, 0.5, 0.0], [0.0, -1.5, 0.5])
    logs = [short_flight(0.6, {"mean_mps": w}, noise=True, seed=s) for s, w in enumerate(winds)]
    logs[1] = copy.deepcopy(logs[1])
    gap = (logs[1].t > 0.2) & (logs[1].t < 0.3)
    logs[1].accel[gap] = np.nan
    logs[1].state[gap] = np.nan
    return stack_logs(logs, "state", "accel")


def _vt(model, **kw):
    cfg = VTConfig.from_config({**conf_yaml("estimator/vt.yaml"), "accel_sigma_mps2": 0.05})
    return VariationalEstimator(model, VTConfig(**{**cfg.__dict__, "solver": "sequential", **kw}))


@pytest.mark.parametrize("metric", ["gauss_newton", "gradient"])
def test_batched_vt_equals_the_torch_sequential_solver(model, batch, metric):
    kw = {"metric": metric, "batch_network_dtype": "float64"}
    fast = _vt(model, **kw).estimate_batch(batch)
    ref = _vt(model, kernel="torch", **kw).estimate_batch(batch)
    assert fast[0].diagnostics["kernel"] == "numba" and "kernel" not in ref[0].diagnostics
    for a, b in zip(fast, ref, strict=True):
        # measured 2.8e-15 m/s (1000 x 1 s of the bench flight)
        assert np.abs(a.wind - b.wind).max() < 1e-10
        assert np.abs(a.wind).max() > 0.05
        rf, rr = (e.diagnostics["residual_rms_mps2"] for e in (a, b))
        assert rf == pytest.approx(rr, rel=1e-10)
        assert a.diagnostics["envelope_outside"] == b.diagnostics["envelope_outside"]


def test_copies_on_one_state_share_the_metric_pass(model):
    """Noisy copies read through their shared true state: one metric pass for all (as the
    torch path), the same winds as each flight's own."""
    log = short_flight(0.5, {"mean_mps": [1.0, 1.0, -1.0]}, noise=True, seed=4)
    copies = [copy.deepcopy(log) for _ in range(3)]
    rng = np.random.default_rng(1)
    for c in copies[1:]:
        c.accel = c.accel + rng.normal(0.0, 0.05, c.accel.shape)
    shared = _vt(model).estimate_batch(stack_logs(copies, "state_true", "accel"))
    own = [_vt(model).estimate_batch(stack_logs([c], "state_true", "accel"))[0] for c in copies]
    for a, b in zip(shared, own, strict=True):
        assert np.abs(a.wind - b.wind).max() < 1e-9  # one flight alone: the parallel solver
    assert np.abs(shared[1].wind - shared[0].wind).max() > 1e-4  # the copies differ


def test_copies_sharing_their_state_arrays_are_read_once(model):
    """Noisy copies sharing their true-state and control arrays (`bench.noisy_copies`) stack as
    expanded views, and the kernel reads the one state for all: the winds of materialised
    copies."""
    log = short_flight(0.5, {"mean_mps": [1.0, 1.0, -1.0]}, noise=True, seed=4)
    rng = np.random.default_rng(1)
    views = [
        dataclasses.replace(log, accel=log.accel + rng.normal(0.0, 0.05, log.accel.shape))
        for _ in range(3)
    ]
    own = [copy.deepcopy(v) for v in views]
    b = stack_logs(views, "state_true", "accel")
    assert b.state.stride(0) == 0 and b.controls.stride(0) == 0
    a = _vt(model).estimate_batch(b)
    c = _vt(model).estimate_batch(stack_logs(own, "state_true", "accel"))
    for x, y in zip(a, c, strict=True):
        np.testing.assert_array_equal(x.wind, y.wind)  # the same arithmetic, bit for bit
        assert x.diagnostics["residual_rms_mps2"] == y.diagnostics["residual_rms_mps2"]
    assert np.abs(a[1].wind - a[0].wind).max() > 1e-4  # the copies differ


@pytest.mark.parametrize("state", ["state_true", "state"])
def test_threads_split_the_flights_for_the_same_winds(model, state):
    """`kernel_threads: 2`: the flights in two groups at once (shared true state and each
    flight's own measured state), the serial solver's winds, residuals and counts."""
    log = short_flight(0.5, {"mean_mps": [1.0, 1.0, -1.0]}, noise=True, seed=4)
    rng = np.random.default_rng(2)
    logs = [  # the true state shared (an expanded view), each measured state its own
        dataclasses.replace(
            log,
            accel=log.accel + rng.normal(0.0, 0.05, log.accel.shape),
            state=log.state + rng.normal(0.0, 1e-3, log.state.shape),
        )
        for _ in range(5)
    ]
    b = stack_logs(logs, state, "accel")
    assert (b.state.stride(0) == 0) == (state == "state_true")
    one, two = (_vt(model, kernel_threads=k).estimate_batch(b) for k in (1, 2))
    for x, y in zip(one, two, strict=True):
        # the networks' BLAS products on 2-3 rows instead of 5: measured 0 here
        assert np.abs(x.wind - y.wind).max() < 1e-12
        assert x.diagnostics["residual_rms_mps2"] == pytest.approx(
            y.diagnostics["residual_rms_mps2"], rel=1e-12
        )
        assert x.diagnostics["envelope_outside"] == y.diagnostics["envelope_outside"]
    assert np.abs(one[1].wind - one[0].wind).max() > 1e-4


def test_kernel_key_checked():
    cfg = conf_yaml("estimator/vt.yaml")
    assert VTConfig.from_config({**cfg, "accel_sigma_mps2": 0.05}).kernel == "auto"
    with pytest.raises(ConfigError, match="estimator.kernel"):
        VTConfig.from_config({**cfg, "accel_sigma_mps2": 0.05, "kernel": "cuda"})
    for bad in (0, 1.5, "two"):
        with pytest.raises(ConfigError, match="estimator.kernel_threads"):
            VTConfig.from_config({**cfg, "accel_sigma_mps2": 0.05, "kernel_threads": bad})


def test_single_flight_solver_through_the_kernel(model):
    """The parallel (single-flight) solver's metric pass and sweeps through the compiled
    model: the torch path's wind, sweeps and out-of-box counts."""
    log = short_flight(1.0, {"mean_mps": [1.0, -0.5, -1.0]}, noise=True, seed=6)
    b = stack_logs(log, "state", "accel")
    vt = _vt(model, solver="parallel")
    assert vt._kernel() is not None  # the compiled path is the one taken
    fast = vt.estimate_batch(b)[0]
    ref = _vt(model, solver="parallel", kernel="torch").estimate_batch(b)[0]
    # measured 8.9e-15 m/s on the bench's 50 s case-3 flight
    assert np.abs(fast.wind - ref.wind).max() < 1e-10
    assert np.abs(fast.wind).max() > 0.05
    for key in ("sweeps", "envelope_outside"):
        assert fast.diagnostics[key] == ref.diagnostics[key]


def test_wrong_shapes_refused_before_the_compiled_loops(model):
    """The compiled loops do not check bounds: the wrappers refuse what would overrun."""
    kernel = NetworkKernel.for_model(model)
    x, u, w = _states(4)
    with pytest.raises(ValueError, match="expected"):
        kernel.jacobian(x[:, :9], u, w)
    with pytest.raises(ValueError, match="time-major"):
        # (B, N, m) where time-major (N, B, m) is expected
        kernel.sequential(x[None], u[None], w[None], np.ones((1, 4), bool), None, True, (0,) * 6)


def test_warm_up_compiles_the_types_the_kernel_passes(model):
    """warm_up's dummy tables have the real tables' types: after it, the real kernel's entry
    points have no signature warm_up did not compile (each new one would be a compile)."""
    from rotorwind.estimation import vt, vt_kernel

    assert vt_kernel.warm_up()
    names = ("_eval", "_vt_sequential", "_hold_transpose", "same_flights", "recursion_one")
    before = {f: len(getattr(vt_kernel, f).signatures) for f in names}
    kernel = NetworkKernel.for_model(model)
    x, u, w = _states(3)
    kernel.jacobian(x, u, w)
    P, _ = kernel.preconditioner(x, u, 400.0)
    xt, ut, zt = x[:, None].copy(), u[:, None].copy(), w[:, None].copy()
    kernel.sequential(xt, ut, zt, np.ones((1, 3), bool), P, True, (0.9, 0.01, 0.01, 1, 1, 1))
    same_flights(x[None].copy())
    # the single-flight solver's call: its validity column a strided view, as in _parallel
    ok = np.ones((1, 3, 1), bool)
    vt._recursion_one(w, P, w, ok[0, :, 0], w[0], w[1], 0.9, 0.01, 0.01, 1.0)
    after = {f: len(getattr(vt_kernel, f).signatures) for f in before}
    assert after == before and min(before.values()) >= 1, (before, after)


def test_copied_constants_equal_the_torch_models():
    """vt_kernel copies four constants of the torch model (so that it imports no torch):
    each equals its original."""
    import inspect

    from rotorwind.estimation import vt_kernel
    from rotorwind.vehicle import aero, rotor

    assert vt_kernel.EPS == aero._EPS
    assert vt_kernel.INFLOW_TOL == rotor._INFLOW_TOL
    assert (
        vt_kernel.BISECT_STEPS == inspect.signature(rotor._bisect).parameters["iterations"].default
    )
    k, _ = aero.velocity_parameter(20.0, 1.5, 1.5)  # v_R = w_r: the floor on |v_R - w_r|
    assert k == pytest.approx(20.0 / vt_kernel.THROUGH_MIN, rel=1e-15)
