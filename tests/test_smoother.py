"""Fixed-interval smoother (issue 12): against a dense batch least-squares solution, the
innovation likelihood against the dense marginal likelihood, the consistency metrics, and
both new estimators end to end on a short simulated flight."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import conf_yaml, short_flight
from scipy import stats

from rotorwind.estimation.base import WindEstimate
from rotorwind.estimation.factory import build_estimator, coefficient_set, estimate
from rotorwind.estimation.linear_gaussian import (
    PseudoMeasurements,
    kalman_filter,
    rts_smoother,
)
from rotorwind.estimation.wind_process import MODELS, discretise
from rotorwind.evaluation.consistency import (
    consistency,
    coverage_2sigma,
    mean_nees,
    nees_band,
    turbulence_psd,
)
from rotorwind.flight.sensors import SensorNoise
from rotorwind.vehicle.params import VehicleParams

THETA = {
    "random_walk": [0.01, 0.002, 0.03],
    "integrated_random_walk": [0.01, 0.002, 0.03],
    "gauss_markov": [0.2, 0.05, 0.1, 4.0, 1e-3],
    "dryden": [0.2, 0.05, 0.1, 100.0, 1e-3],
}


def _problem(model, M=40, seed=0):
    rng = np.random.default_rng(seed)
    d = discretise(model, np.array([THETA[model]]), 0.1, 30.0)
    A = 0.05 * rng.standard_normal((M, 3, 3))
    R = 0.01 * np.eye(3) + A @ np.swapaxes(A, 1, 2)  # correlated, time-varying
    ok = np.ones(M, bool)
    ok[15:22] = False  # a dropout
    return d, PseudoMeasurements(rng.standard_normal((M, 3)), R, ok, 1)


def _dense(d, pm):
    """Posterior mean, covariance and the marginal likelihood of the stacked states by dense
    linear algebra: prior precision D^T W D (D: s -> (s_0, s_1 - F s_0, ...)) plus the
    measurement information of the measured samples."""
    F, Q, C, P0 = d.F[0], d.Q[0], d.C[0], d.P0[0]
    n, M = F.shape[0], len(pm.m)
    D = np.eye(n * M)
    for k in range(1, M):
        D[k * n : (k + 1) * n, (k - 1) * n : k * n] = -F
    W = np.zeros((n * M, n * M))
    W[:n, :n] = np.linalg.inv(P0)
    for k in range(1, M):
        W[k * n : (k + 1) * n, k * n : (k + 1) * n] = np.linalg.inv(Q)
    prior_prec = D.T @ W @ D
    rows = np.flatnonzero(pm.ok)
    H = np.zeros((3 * len(rows), n * M))
    Rb = np.zeros((3 * len(rows), 3 * len(rows)))
    for j, k in enumerate(rows):
        H[3 * j : 3 * j + 3, k * n : (k + 1) * n] = C
        Rb[3 * j : 3 * j + 3, 3 * j : 3 * j + 3] = pm.R[k]
    y = pm.m[rows].ravel()
    Ri = np.linalg.inv(Rb)
    cov = np.linalg.inv(prior_prec + H.T @ Ri @ H)
    mean = cov @ H.T @ Ri @ y
    # Prior covariance without inverting Q (ill-conditioned for the integrated random walk).
    Dinv = np.linalg.inv(D)  # unit lower block-triangular
    Winv = np.zeros_like(W)
    Winv[:n, :n] = P0
    for k in range(1, M):
        Winv[k * n : (k + 1) * n, k * n : (k + 1) * n] = Q
    prior_cov = Dinv @ Winv @ Dinv.T
    ll = stats.multivariate_normal(np.zeros(len(y)), H @ prior_cov @ H.T + Rb).logpdf(y)
    return mean.reshape(M, n), cov, ll


@pytest.mark.parametrize("model", MODELS)
def test_smoother_equals_dense_batch_least_squares(model):
    d, pm = _problem(model)
    fr = kalman_filter(d, pm)
    xs, Ps = rts_smoother(d, fr)
    mean, cov, ll = _dense(d, pm)
    n = d.F.shape[-1]
    scale = np.abs(mean).max()
    assert np.abs(xs[:, 0] - mean).max() <= 1e-8 * scale  # measured ~1e-12 relative
    blocks = np.stack([cov[k * n : (k + 1) * n, k * n : (k + 1) * n] for k in range(len(mean))])
    assert np.abs(Ps[:, 0] - blocks).max() <= 1e-8 * np.abs(blocks).max()
    # The innovation likelihood is the exact marginal likelihood of the linear model.
    assert fr.loglik[0] == pytest.approx(ll, rel=1e-9, abs=1e-7)


def test_consistency_metrics_on_gaussian_errors():
    rng = np.random.default_rng(5)
    N = 200_000
    std = np.array([0.1, 0.2, 0.05]) * np.ones((N, 3))
    err = rng.standard_normal((N, 3)) * std
    cov = np.zeros((N, 3, 3))
    cov[:, [0, 1, 2], [0, 1, 2]] = std**2
    cover = coverage_2sigma(err, std)
    assert np.allclose(cover, stats.norm.cdf(2) - stats.norm.cdf(-2), atol=3e-3)  # 0.9545
    assert mean_nees(err, cov) == pytest.approx(3.0, abs=0.03)
    assert mean_nees(2 * err, cov) == pytest.approx(12.0, abs=0.12)  # error bars 2x too small
    lo, hi = nees_band(20)
    assert lo == pytest.approx(stats.chi2.ppf(0.025, 60) / 20) and lo < 3 < hi
    t = np.arange(N) * 0.01
    out = consistency(t, err, np.zeros((N, 3)), std, cov, start=1000.0)
    assert out["coverage_2sigma"] == pytest.approx(coverage_2sigma(err[t >= 1000], std[t >= 1000]))


def test_turbulence_psd_of_white_noise_is_flat():
    rng = np.random.default_rng(2)
    t = np.arange(20000) * 0.01
    w = rng.standard_normal((len(t), 3)) * 0.1
    psd = turbulence_psd(t, w, w, segment_s=10.0)
    # one-sided PSD of white noise of variance s^2 sampled at fs: 2 s^2 / fs
    assert np.median(psd["est"][1:-1], 0) == pytest.approx([2 * 0.01 / 100] * 3, rel=0.1)
    np.testing.assert_array_equal(psd["est"], psd["true"])


@pytest.fixture(scope="module")
def gust_log():
    """8 s at 30 m/s, a 1-cosine updraft of 1 m/s over 60 m at t = 3 s, paper noise."""
    wind = {"one_minus_cosine": {"t0_s": 3.0, "length_m": 60.0, "amplitude_mps": [0, 0, -1.0]}}
    return short_flight(8.0, wind, noise=True, seed=3)


@pytest.fixture(scope="module")
def setup():
    params = VehicleParams.from_config(conf_yaml("vehicle/shrouded_fan.yaml"))
    sensors = SensorNoise.from_config(conf_yaml("sensors/paper.yaml"))
    return params, sensors, coefficient_set("networks", params)


@pytest.mark.parametrize("name", ["smoother", "ekf_accel"])
def test_end_to_end_short_flight(name, gust_log, setup, tmp_path):
    params, sensors, coefs = setup
    cfg = conf_yaml(f"estimator/{name}.yaml")
    cfg["accel_sigma_mps2"] = sensors.accel_sigma
    (est,) = estimate(build_estimator(cfg, params, sensors, coefs), gust_log)
    err = est.wind - gust_log.wind_true
    keep = gust_log.t >= 1.0
    rmse = np.sqrt((err[keep] ** 2).mean(0))
    bound = 0.05 if name == "smoother" else 0.1
    assert np.all(rmse < bound), rmse  # measured smoother max 0.018, ekf_accel max 0.043
    peak = est.wind[:, 2].min()
    # The gust's peak: measured -0.981 (smoother) and -1.108 (ekf_accel, causal: overshoots).
    assert peak == pytest.approx(-1.0, abs=0.08 if name == "smoother" else 0.2)
    std = est.extra["wind_std"]
    assert std.shape == (len(est.t), 3) and np.all(std > 0)
    assert est.diagnostics["wind_model"] in MODELS
    path = est.save(tmp_path / "estimate.npz")
    back = WindEstimate.load(path)
    np.testing.assert_array_equal(back.extra["wind_std"], std)


def test_joint_stage_lowers_the_error(gust_log, setup):
    """The state-and-wind stage (the moment equations and the states' kinematics) against the
    wind-only smoother on the same log: measured 3-D rmse 0.0213 against 0.0239 m/s."""
    params, sensors, coefs = setup
    rmse = []
    for passes in (0, 2):
        cfg = conf_yaml("estimator/smoother.yaml")
        cfg["accel_sigma_mps2"] = sensors.accel_sigma
        cfg["joint"]["passes"] = passes
        (est,) = estimate(build_estimator(cfg, params, sensors, coefs), gust_log)
        keep = gust_log.t >= 1.0
        rmse.append(np.sqrt(((est.wind - gust_log.wind_true)[keep] ** 2).sum(1).mean()))
        assert ("joint_pass_change_mps" in est.diagnostics) == (passes > 0)
    assert rmse[1] < 0.95 * rmse[0], rmse


def test_dropout_in_a_flight_log(gust_log, setup):
    """1 s without any measurement: the smoother bridges it; the std of w_g (whose wind model
    the likelihood gave a large process noise on this log) peaks inside the gap and falls back
    once the measurements return (u_g, v_g: steady winds, tiny process noise, barely grow)."""
    import copy

    params, sensors, coefs = setup
    log = copy.deepcopy(gust_log)
    gap = (log.t >= 5.0) & (log.t < 6.0)
    log.accel[gap] = np.nan
    log.state[gap] = np.nan
    cfg = conf_yaml("estimator/smoother.yaml")
    cfg["accel_sigma_mps2"] = sensors.accel_sigma
    (est,) = estimate(build_estimator(cfg, params, sensors, coefs), log)
    assert not est.covered[gap].any() and np.isfinite(est.wind).all()
    std = est.extra["wind_std"]
    inside = std[gap, 2].max()
    before = std[(log.t >= 4.5) & (log.t < 5.0), 2].mean()
    after = std[(log.t >= 6.0) & (log.t < 6.5), 2].mean()
    assert inside > 2 * before and inside > 2 * after  # measured 0.061 against 0.026
    k = int(np.argmax(std[gap, 2]))
    assert 0.3 < k / gap.sum() < 0.7  # mid-gap
    err = np.abs(est.wind - log.wind_true)[gap]
    assert np.all(err.max(0) < 3 * inside + 0.02)  # the gap's error within its error bars


def test_ekf_accel_with_fixed_constants_is_causal(gust_log, setup):
    """tune: false: the estimate up to t depends on the measurements up to t only, every
    linearisation pass included (altering the log after 5 s leaves it unchanged before)."""
    import copy

    params, sensors, coefs = setup
    cfg = conf_yaml("estimator/ekf_accel.yaml")
    cfg.update(accel_sigma_mps2=sensors.accel_sigma, tune=False, wind_model="random_walk")
    est = build_estimator(cfg, params, sensors, coefs)
    (a,) = estimate(est, gust_log)
    log = copy.deepcopy(gust_log)
    later = log.t > 5.0
    log.accel[later] += 0.3
    (b,) = estimate(est, log)
    before = ~later
    np.testing.assert_allclose(b.wind[before], a.wind[before], rtol=0, atol=1e-12)
    assert np.abs(b.wind[later] - a.wind[later]).max() > 0.1  # and it does see the change
