"""The EKF's compiled parts (`estimation/ekf_kernel.py`, issue 14): f_NN's values are the torch
network model's, the linearised window recursion is the RK4 step of the error system, and
the parallel filter through them is the torch sequential filter's (dropouts and the
out-of-box counts included)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from flight_fixtures import turbulent_flight
from test_vt_kernel import _states

from rotorwind.estimation import ekf_kernel
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter
from rotorwind.estimation.ekf_kernel import RhsKernel, solve_window
from rotorwind.estimation.nn_model import network_model
from rotorwind.flight.sensors import PAPER_STATE_SIGMA
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle

pytest.importorskip("numba")  # a dependency (pyproject); the filter falls back without it


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


def test_rhs_equals_the_torch_model(model):
    """x_dot at states over the envelope (hover, steep descent, zero flow included), and the
    out-of-box masks the torch model's counter sees."""
    x, u, w = _states(600, seed=3)
    f, masks = RhsKernel.for_model(model).rhs(x, u, w)
    with torch.no_grad():
        ref = model.rhs(*(torch.from_numpy(a) for a in (x, u, w))).numpy()
    # measured 4.6e-13 relative to max(1, |x_dot|) on 4000 such states
    assert (np.abs(f - ref) / np.maximum(1.0, np.abs(ref))).max() < 1e-11
    assert np.abs(ref[:, 6:9]).max() > 1.0  # the moments are compared, not only forces
    from test_vt_kernel import _box_inputs

    env = copy.copy(model.loads.envelope)
    env.reset()
    env.update(*_box_inputs(model, x, u, w))
    assert masks.sum(0).tolist() == [env.outside[k] for k in ("alpha", "k", "gamma")]
    assert masks.any()


def test_rhs_keeps_the_leading_shape(model):
    x, u, w = _states(24)
    kernel = RhsKernel.for_model(model)
    f, masks = kernel.rhs(x.reshape(2, 3, 4, 12), u.reshape(2, 3, 4, 4), w.reshape(2, 3, 4, 3))
    flat, _ = kernel.rhs(x, u, w)
    assert f.shape == (2, 3, 4, 12) and masks.shape == (2, 3, 4, 3)
    assert np.array_equal(f.reshape(-1, 12), flat)
    with pytest.raises(ValueError, match="expected"):
        kernel.rhs(x, u[:, :3], w)


def test_kernel_only_for_models_it_reproduces(model):
    params = default_vehicle()
    assert RhsKernel.for_model(network_model(params, AnalyticCoefficientSet(params))) is None
    assert RhsKernel.for_model(model) is RhsKernel.for_model(model)  # memoised


def _rk4_reference(Mcl, KC, seg, oks, rho, dt):
    """The linearised recursion as the parallel solver wrote it before (numpy): an RK4 step of
    e' = (Mcl + gap_k KC) e from each node, residuals added, node by node."""
    B, W = seg.shape
    d = np.zeros((B, W + 1, 15))
    dst = np.zeros((B, W, 4, 15))
    for b in range(B):
        for n in range(W):
            M, K = Mcl[seg[b, n]], KC[seg[b, n]]

            def slope(k, v, b=b, n=n, M=M, K=K):
                return M @ v + (1.0 - oks[b, n, k]) * (K @ v)

            v = d[b, n]
            slopes = []
            for k in range(4):
                if k:
                    v = d[b, n] + (0.5, 0.5, 1.0)[k - 1] * dt * slopes[-1] + rho[b, n, k - 1]
                dst[b, n, k] = v
                slopes.append(slope(k, v))
            incr = slopes[0] + 2 * slopes[1] + 2 * slopes[2] + slopes[3]
            d[b, n + 1] = d[b, n] + dt / 6 * incr + rho[b, n, 3]
    return d, dst


def test_affine_sweep_is_the_rk4_step_of_the_error_system():
    rng = np.random.default_rng(4)
    B, W, S = 3, 17, 4
    Mcl = rng.normal(size=(S, 15, 15))
    KC = rng.normal(size=(S, 15, 15))
    seg = rng.integers(0, S, size=(B, W))
    oks = (rng.random((B, W, 4)) > 0.2).astype(float)  # dropouts at some stages
    rho = rng.normal(size=(B, W, 4, 15)) * 1e-3
    d, dst = solve_window(Mcl, KC, seg, oks, rho, 0.01)
    d_ref, dst_ref = _rk4_reference(Mcl, KC, seg, oks, rho, 0.01)
    assert np.allclose(d, d_ref, rtol=1e-12, atol=1e-15)
    assert np.allclose(dst, dst_ref, rtol=1e-12, atol=1e-15)
    assert np.abs(d).max() > 1e-3  # the residuals moved it


def test_stage_slopes_and_residuals_equal_numpy():
    """`stage_slopes` and `rk4_residuals` against the numpy expressions they replace."""
    rng = np.random.default_rng(8)
    B, W = 2, 9
    f = rng.normal(size=(B, W, 4, 12))
    K = rng.normal(size=(B, W, 15, 12))
    zs, S = rng.normal(size=(B, W, 4, 12)), rng.normal(size=(B, W, 4, 15))
    oks = (rng.random((B, W, 4)) > 0.3).astype(float)
    D = np.empty((B, W, 4, 15))
    ekf_kernel.stage_slopes(f, K, zs, S, oks, 0.1, D)
    ref = np.einsum("bnij,bnsj->bnsi", K, (zs - S[..., :12]) * oks[..., None])
    ref[..., :12] += f
    ref[..., 12:] -= 0.1 * S[..., 12:]
    assert np.allclose(D, ref, rtol=1e-13, atol=1e-13)
    G, T, dt = rng.normal(size=(B, W + 1, 15)), rng.normal(size=(B, W, 3, 15)), 0.01
    rho = np.empty((B, W, 4, 15))
    ekf_kernel.rk4_residuals(G, T, D, dt, rho)
    for k, a in enumerate(ekf_kernel.RK4_NODES):
        assert np.allclose(rho[:, :, k], G[:, :-1] + a * dt * D[:, :, k] - T[:, :, k], atol=1e-14)
    incr = D[:, :, 0] + 2 * D[:, :, 1] + 2 * D[:, :, 2] + D[:, :, 3]
    assert np.allclose(rho[:, :, 3], G[:, :-1] + dt / 6 * incr - G[:, 1:], atol=1e-14)


@pytest.fixture(scope="module")
def flights():
    """Two noisy 1.2 s flights in turbulence, one with a 0.3 s dropout."""
    logs = [turbulent_flight(1.2, seed) for seed in (5, 6)]
    logs[1] = copy.deepcopy(logs[1])
    gap = (logs[1].t > 0.4) & (logs[1].t < 0.7)
    logs[1].state[gap] = np.nan
    return logs


def _estimate(model, logs, **cfg):
    est = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA, **cfg))
    model.loads.envelope.reset()
    out = est.estimate_batch(stack_logs(logs, "state", "state"))
    return out, dict(model.loads.envelope.outside), model.loads.envelope.total


def test_parallel_filter_through_the_kernel_equals_the_torch_sequential_filter(model, flights):
    seq, seq_out, seq_total = _estimate(model, flights, solver="sequential")
    par, par_out, par_total = _estimate(model, flights, solver="parallel", window=40)
    torch_par, _, _ = _estimate(model, flights, solver="parallel", window=40, kernel="torch")
    for s, p, t in zip(seq, par, torch_par, strict=True):
        # the parallel solver's own tolerance (tests/test_ekf_parallel.py: 1e-9 m/s)
        assert np.abs(p.wind - s.wind).max() < 1e-9
        assert np.abs(p.wind - t.wind).max() < 1e-9
        assert p.diagnostics["refreshes"] == s.diagnostics["refreshes"]
    # every point of the final trajectory counted once, as by the sequential filter
    assert (par_out, par_total) == (seq_out, seq_total)


def test_warm_up_compiles_the_types_the_filter_passes(model, flights):
    """warm_up's dummy tables have the real tables' types: the filter's calls add no
    signature (each new one would be a compile in every test worker)."""
    assert ekf_kernel.warm_up()
    names = ("_rhs", "affine_sweep")
    before = {f: len(getattr(ekf_kernel, f).signatures) for f in names}
    _estimate(model, flights[1:], solver="parallel", window=40)
    after = {f: len(getattr(ekf_kernel, f).signatures) for f in names}
    assert after == before and min(before.values()) >= 1, (before, after)
