"""The smoother's state-and-wind stage (issue 12): the time-varying Kalman/RTS smoother and
its decorrelation of shared noise against a dense joint-Gaussian solution, the split
linearisation against autograd of the full rhs, and the config errors."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml
from scipy import stats

from rotorwind.errors import ConfigError
from rotorwind.estimation.ekf_accel import AccelFilterConfig, JointConfig
from rotorwind.estimation.factory import coefficient_set
from rotorwind.estimation.linear_gaussian import (
    TimeVarying,
    decorrelate,
    tv_smoother,
    tv_smoother_compiled,
)
from rotorwind.estimation.nn_model import network_model
from rotorwind.estimation.smoother import linearise_dynamics
from rotorwind.vehicle.params import VehicleParams


def _problem(N=30, n=4, d=3, seed=0, correlated=True):
    """A random time-varying model with offsets, a dropout and (correlated) noise: the model,
    the joint covariance of every step's (e_k, v_k) (N, n + d, n + d), and a draw of y."""
    rng = np.random.default_rng(seed)
    F = np.eye(n) + 0.1 * rng.standard_normal((N, n, n))
    b = 0.3 * rng.standard_normal((N, n))
    H = rng.standard_normal((N, d, n))
    G = 0.3 * rng.standard_normal((N, n + d, n + d))
    W = G @ np.swapaxes(G, 1, 2) + 0.05 * np.eye(n + d)  # cov of (e_k, v_k)
    if not correlated:
        W[:, :n, n:] = W[:, n:, :n] = 0.0
    m0, P0 = rng.standard_normal(n), np.diag(rng.uniform(0.5, 2.0, n))
    ok = np.ones(N, bool)
    ok[10:14] = False
    y = rng.standard_normal((N, d))
    tv = TimeVarying(F, b, W[:, :n, :n], H, W[:, n:, n:], y, m0, P0, ok)
    return tv, W


def _dense(tv, W):
    """Posterior mean and marginal covariances of every s_k and the likelihood of the measured
    y, from the joint Gaussian of (s, y) as linear maps of the noise (s_0 - m0, e_k, v_k)."""
    N, n = tv.b.shape
    d = tv.H.shape[1]
    nz = n + N * (n + d)
    Ls, Ly = np.zeros((N, n, nz)), np.zeros((N, d, nz))
    ms, my = np.zeros((N, n)), np.zeros((N, d))
    Ls[0][:, :n], ms[0] = np.eye(n), tv.m0
    for k in range(N):
        e_col, v_col = n + k * (n + d), n + k * (n + d) + n
        Ly[k] = tv.H[k] @ Ls[k]
        Ly[k][:, v_col : v_col + d] += np.eye(d)
        my[k] = tv.H[k] @ ms[k]
        if k + 1 < N:
            Ls[k + 1] = tv.F[k] @ Ls[k]
            Ls[k + 1][:, e_col : e_col + n] += np.eye(n)
            ms[k + 1] = tv.F[k] @ ms[k] + tv.b[k]
    Z = np.zeros((nz, nz))
    Z[:n, :n] = tv.P0
    for k in range(N):
        i = n + k * (n + d)
        Z[i : i + n + d, i : i + n + d] = W[k]
    rows = np.flatnonzero(tv.ok)
    A = Ly[rows].reshape(-1, nz)
    yv, mu = tv.y[rows].ravel(), my[rows].ravel()
    Syy = A @ Z @ A.T
    gain = np.linalg.solve(Syy, yv - mu)
    mean = np.stack([ms[k] + Ls[k] @ Z @ A.T @ gain for k in range(N)])
    cov = np.stack(
        [
            Ls[k] @ Z @ Ls[k].T - Ls[k] @ Z @ A.T @ np.linalg.solve(Syy, A @ Z @ Ls[k].T)
            for k in range(N)
        ]
    )
    return mean, cov, stats.multivariate_normal(mu, Syy).logpdf(yv)


@pytest.mark.parametrize("correlated", [False, True])
def test_time_varying_smoother_equals_dense_solution(correlated):
    tv, W = _problem(correlated=correlated)
    n = tv.b.shape[1]
    model = decorrelate(tv, W[:, :n, n:]) if correlated else tv
    xs, Ps, ll = tv_smoother(model)
    mean, cov, ll_dense = _dense(tv, W)
    assert np.abs(xs - mean).max() <= 1e-9 * np.abs(mean).max()  # measured 4e-14 relative
    assert np.abs(Ps - cov).max() <= 1e-9 * np.abs(cov).max()  # measured 3e-14
    assert ll == pytest.approx(ll_dense, rel=1e-10)  # exact marginal likelihood (4e-13 abs)


def test_ignoring_the_correlation_is_wrong():
    """The decorrelation matters: the same model with the cross term dropped is not the dense
    posterior (so the test above can fail)."""
    tv, W = _problem(correlated=True)
    xs, _, _ = tv_smoother(tv)
    mean, _, _ = _dense(tv, W)
    assert np.abs(xs - mean).max() > 0.05 * np.abs(mean).max()  # measured 0.32


@pytest.fixture(scope="module")
def model():
    params = VehicleParams.from_config(conf_yaml("vehicle/shrouded_fan.yaml"))
    return network_model(params, coefficient_set("networks", params))


@pytest.mark.parametrize("kernel", ["auto", "torch"])
def test_split_linearisation_equals_autograd_of_the_rhs(model, kernel):
    """Only g and the moment rows go back through the networks; the kinematic rows are
    differentiated apart (g's rows by the compiled kernel with "auto"): the Jacobians equal
    autograd of the full rhs (round-off), and each sample is counted once."""
    rng = np.random.default_rng(1)
    N = 16
    x = np.zeros((N, 12))
    x[:, 0] = 30.0 + rng.normal(0, 1, N)
    x[:, 1:3] = rng.normal(0, 1, (N, 2))
    x[:, 3:6] = rng.normal(0, 0.2, (N, 3))
    x[:, 6:9] = rng.normal(0, 0.1, (N, 3))
    x[:, 11] = -100.0
    u = np.tile([0.05, 0.0, 0.0, 0.6], (N, 1)) + rng.normal(0, 0.02, (N, 4))
    w = rng.normal(0, 1, (N, 3))
    xt, ut, wt = (torch.as_tensor(a) for a in (x, u, w))
    model.loads.envelope.reset()
    h, Jx, Jw = linearise_dynamics(model, xt, ut, wt, chunk=7, kernel=kernel)
    assert model.loads.envelope.total == N
    with torch.enable_grad():
        xx, ww = xt.clone().requires_grad_(True), wt.clone().requires_grad_(True)
        f = model.rhs(xx, ut, ww)[:, :9]
        rows = [torch.autograd.grad(f[:, k].sum(), [xx, ww], retain_graph=True) for k in range(9)]
    ref_x = torch.stack([r[0] for r in rows], 1).numpy()
    ref_w = torch.stack([r[1] for r in rows], 1).numpy()
    np.testing.assert_allclose(h[:, 3:], f.detach().numpy(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(Jx[:, 3:], ref_x, rtol=0, atol=1e-10)
    np.testing.assert_allclose(Jw[:, 3:], ref_w, rtol=0, atol=1e-10)
    g = model.specific_force(xt, ut, wt).numpy()
    np.testing.assert_allclose(h[:, :3], g, rtol=0, atol=1e-12)
    with torch.enable_grad():
        xx, ww = xt.clone().requires_grad_(True), wt.clone().requires_grad_(True)
        ga = model.specific_force(xx, ut, ww)
        rows = [torch.autograd.grad(ga[:, k].sum(), [xx, ww], retain_graph=True) for k in range(3)]
    np.testing.assert_allclose(Jx[:, :3], torch.stack([r[0] for r in rows], 1), rtol=0, atol=1e-10)
    np.testing.assert_allclose(Jw[:, :3], torch.stack([r[1] for r in rows], 1), rtol=0, atol=1e-10)


def test_joint_config_errors_name_the_key():
    cfg = conf_yaml("estimator/smoother.yaml")
    cfg["accel_sigma_mps2"] = 0.05
    ok = AccelFilterConfig.from_config(cfg, (0.1,) * 12)
    assert isinstance(ok.joint, JointConfig) and len(ok.joint.process_sigma) == 9
    assert ok.model_error_std == (0.0, 0.014, 0.004)  # the shipped error-bar floor
    good = cfg["joint"]
    cfg["joint"] = {**good, "rate_sigma": 0.0}
    with pytest.raises(ConfigError, match="estimator.joint.rate_sigma"):
        AccelFilterConfig.from_config(cfg, (0.1,) * 12)
    for key, bad in (("tuned_passes", 0), ("model_error_std_mps", [0.0, -0.01, 0.0])):
        with pytest.raises(ConfigError, match=f"estimator.{key}"):
            AccelFilterConfig.from_config({**cfg, "joint": good, key: bad}, (0.1,) * 12)
    with pytest.raises(ConfigError, match="estimator.joint.presmooth_s"):
        AccelFilterConfig.from_config({**cfg, "joint": {**good, "presmooth_s": -0.01}}, (0.1,) * 12)
    # the window means the same time at any log rate: 5 samples at 100 Hz, 3 at 50 Hz
    assert [ok.joint.presmooth_samples(dt) for dt in (0.01, 0.02, 0.005)] == [5, 3, 11]
    cfg["joint"] = "yes"
    with pytest.raises(ConfigError, match="estimator.joint"):
        AccelFilterConfig.from_config(cfg, (0.1,) * 12)
    accel = conf_yaml("estimator/ekf_accel.yaml")
    accel["accel_sigma_mps2"] = 0.05
    assert AccelFilterConfig.from_config(accel, (0.1,) * 12).joint is None  # causal filter: none


def test_compiled_smoother_equals_the_sequential_recursion():
    """The production recursion (tv_smoother_compiled, `kalman_kernel`) against the numpy
    step-by-step reference."""
    tv, W = _problem(N=203, correlated=True)
    n = tv.b.shape[1]
    model = decorrelate(tv, W[:, :n, n:])
    xs, Ps, ll = tv_smoother(model)
    xs2, Ps2, ll2 = tv_smoother_compiled(model)
    assert np.abs(xs - xs2).max() <= 1e-11 * np.abs(xs).max()  # measured 3e-15 absolute
    assert np.abs(Ps - Ps2).max() <= 1e-11 * np.abs(Ps).max()
    assert ll2 == pytest.approx(ll, rel=1e-12)
