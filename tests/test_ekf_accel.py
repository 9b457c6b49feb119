"""Accelerometer-aided filter (issue 12): wind process models, the Kalman recursion, likelihood
tuning, dropouts, consistency on a linear simulation."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import conf_yaml
from scipy import stats

from rotorwind.errors import ConfigError
from rotorwind.estimation.ekf_accel import AccelFilterConfig
from rotorwind.estimation.likelihood_tuning import TuningConfig, maximise, tune
from rotorwind.estimation.linear_gaussian import (
    PseudoMeasurements,
    innovation_loglik_sequential,
    kalman_filter,
    kalman_filter_sequential,
    rts_smoother,
    rts_smoother_sequential,
    wind_moments,
)
from rotorwind.estimation.wind_process import (
    MODELS,
    Prior,
    _axis_blocks,
    discretise,
    discretise_axis,
    van_loan,
)
from rotorwind.evaluation.consistency import nees, nees_band

THETA = {
    "random_walk": [0.01, 0.002, 0.03],
    "integrated_random_walk": [0.01, 0.002, 0.03],
    "gauss_markov": [0.2, 0.05, 0.1, 4.0, 1e-3],
    "dryden": [0.2, 0.05, 0.1, 100.0, 1e-3],
}


def _pm(m, r, ok=None):
    """Pseudo-measurements m (M, 3) with covariance r I (or (M, 3, 3))."""
    M = len(m)
    R = np.broadcast_to(r * np.eye(3), (M, 3, 3)).copy() if np.isscalar(r) else r
    return PseudoMeasurements(m, R, np.ones(M, bool) if ok is None else ok, 1)


def _simulate(model, theta, dt, M, r, rng, airspeed=30.0):
    """A draw of the model's own process and measurements of it: (wind (M,3), pm)."""
    d = discretise(model, np.asarray(theta)[None], dt, airspeed)
    n = d.F.shape[-1]
    s = rng.multivariate_normal(np.zeros(n), d.P0[0])
    Lq = np.linalg.cholesky(d.Q[0] + 1e-300 * np.eye(n))
    wind = np.zeros((M, 3))
    for k in range(M):
        if k:
            s = d.F[0] @ s + Lq @ rng.standard_normal(n)
        wind[k] = d.C[0] @ s
    return wind, _pm(wind + np.sqrt(r) * rng.standard_normal((M, 3)), r)


@pytest.mark.parametrize("model", MODELS)
def test_closed_form_discretisation_matches_van_loan(model):
    for axis in range(3):
        A, Qc, _, _ = _axis_blocks(model, axis, np.array([THETA[model]]), 30.0, Prior())
        F1, Q1 = van_loan(A, Qc, 0.1)
        F2, Q2 = discretise_axis(A, Qc, 0.1)
        np.testing.assert_allclose(F2, F1, atol=1e-14)
        np.testing.assert_allclose(Q2, Q1, rtol=1e-10, atol=1e-16)  # measured 2e-16 relative


def test_dryden_stationary_std_is_sigma():
    """The shaping filters' stationary output std is the sigma asked for (Lyapunov on the
    discrete model, mean state left out)."""
    from scipy.linalg import solve_discrete_lyapunov

    d = discretise("dryden", np.array([THETA["dryden"]]), 0.01, 30.0)
    for axis, blk in ((0, slice(1, 2)), (1, slice(3, 5)), (2, slice(6, 8))):
        P = solve_discrete_lyapunov(d.F[0][blk, blk], d.Q[0][blk, blk])
        c = d.C[0, axis, blk]
        assert np.sqrt(c @ P @ c) == pytest.approx(THETA["dryden"][axis], rel=1e-9)


def test_scalar_gain_against_closed_form():
    """Random walk, unit measurement map: the steady gain of x+ = x + e (q), m = x + v (r) is
    K = P-/(P- + r) with P- = (q + sqrt(q^2 + 4 q r)) / 2, and the first one P0 / (P0 + r)."""
    q_c, dt, r, M = 0.04, 0.01, 0.02, 4000
    pm = _pm(np.zeros((M, 3)), r)
    d = discretise("random_walk", np.array([[q_c] * 3]), dt, 30.0, Prior(wind_sigma=2.0))
    fr = kalman_filter(d, pm)
    q = q_c * dt
    p_minus = 0.5 * (q + np.sqrt(q * q + 4 * q * r))
    K_closed = p_minus / (p_minus + r)
    K_filter = fr.Pf[:, 0, 0, 0] / r  # scalar Kalman: P+ = K r
    assert K_filter[-1] == pytest.approx(K_closed, rel=1e-10)
    assert K_filter[0] == pytest.approx(4.0 / (4.0 + r), rel=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_compiled_recursions_equal_the_numpy_references(model):
    """`kalman_filter` and `rts_smoother` (compiled, `kalman_kernel`) against the numpy
    step-by-step references, two candidates, a dropout."""
    rng = np.random.default_rng(3)
    M = 700
    A = rng.standard_normal((M, 3, 3)) * 0.01
    R = 0.01 * np.eye(3) + A @ np.swapaxes(A, 1, 2)
    ok = np.ones(M, bool)
    ok[200:260] = False
    pm = PseudoMeasurements(rng.standard_normal((M, 3)) * 0.3, R, ok, 1)
    d = discretise(model, np.array([THETA[model], THETA[model]]) * [[1.0], [2.0]], 0.01, 30.0)
    a, b = kalman_filter(d, pm), kalman_filter_sequential(d, pm)
    for name in ("xf", "Pf", "e", "S"):
        x, y = getattr(a, name), getattr(b, name)
        assert np.abs(x - y).max() <= 1e-9 * max(1.0, np.abs(y).max())  # measured <= 1e-12
    np.testing.assert_allclose(a.loglik, b.loglik, rtol=1e-11)
    xs, Ps = rts_smoother(d, a)
    xs2, Ps2 = rts_smoother_sequential(d, b)
    assert np.abs(xs - xs2).max() <= 1e-9 * max(1.0, np.abs(xs2).max())
    assert np.abs(Ps - Ps2).max() <= 1e-9 * np.abs(Ps2).max()


@pytest.mark.parametrize("model", MODELS)
def test_tuning_loglik_equals_the_sequential_filters(model):
    """The tuning's loglik-only recursion is the sequential filter's likelihood (issue 14)."""
    rng = np.random.default_rng(5)
    M = 400
    A = rng.standard_normal((M, 3, 3)) * 0.01
    R = 0.01 * np.eye(3) + A @ np.swapaxes(A, 1, 2)
    ok = np.ones(M, bool)
    ok[100:130] = False
    pm = PseudoMeasurements(rng.standard_normal((M, 3)) * 0.3, R, ok, 10)
    theta = np.array([THETA[model]] * 3) * [[1.0], [3.0], [0.3]]
    d = discretise(model, theta, 0.1, 30.0)
    ll = innovation_loglik_sequential(d, pm)
    # compiled (candidates innermost, Cholesky) against numpy and against the compiled filter
    # that stores the states (one candidate at a time, LU): the same recursion to round-off
    np.testing.assert_allclose(ll, kalman_filter_sequential(d, pm).loglik, rtol=1e-12)
    np.testing.assert_allclose(ll, kalman_filter(d, pm).loglik, rtol=1e-13)


def test_warm_up_compiles_the_types_the_callers_pass():
    """kalman_kernel.warm_up's arrays have the callers' types: the filter, smoother and
    tuning calls add no signature (each would be a compile in every test worker)."""
    from rotorwind.estimation import kalman_kernel

    assert kalman_kernel.warm_up()
    names = ("constant_filter", "candidates_loglik", "rts", "varying_filter")
    before = {f: len(getattr(kalman_kernel, f).signatures) for f in names}
    rng = np.random.default_rng(1)
    pm = _pm(rng.standard_normal((50, 3)), 0.01)
    d = discretise("dryden", np.array([THETA["dryden"]]), 0.01, 30.0)
    rts_smoother(d, kalman_filter(d, pm))
    innovation_loglik_sequential(d, pm)
    from test_smoother_joint import _problem

    from rotorwind.estimation.linear_gaussian import tv_smoother_compiled

    tv_smoother_compiled(_problem(N=20, correlated=False)[0])
    after = {f: len(getattr(kalman_kernel, f).signatures) for f in names}
    assert after == before and min(before.values()) >= 1, (before, after)


def test_covariance_grows_in_a_dropout_and_shrinks_when_it_ends():
    M = 1000
    ok = np.ones(M, bool)
    ok[400:600] = False
    pm = _pm(np.zeros((M, 3)), 0.05, ok)
    d = discretise("random_walk", np.array([[0.01] * 3]), 0.01, 30.0)
    fr = kalman_filter(d, pm)
    _, cov = wind_moments(d, fr.xf, fr.Pf)
    var = cov[:, 0, 0]
    assert np.all(np.diff(var[400:600]) > 0)  # predicted through the gap: grows
    p_minus = var[599] + 0.01 * 0.01  # predicted one more step: + q dt
    assert var[600] == pytest.approx(p_minus * 0.05 / (p_minus + 0.05), rel=1e-9)  # scalar update
    assert var[600] < 0.7 * var[599]
    assert var[700] < var[600]
    xs, Ps = rts_smoother(d, fr)
    _, cs = wind_moments(d, xs, Ps)
    assert cs[500, 0, 0] < var[599]  # the smoother sees both ends of the gap
    assert 400 + np.argmax(cs[400:600, 0, 0]) in (499, 500)  # most uncertain mid-gap


def test_nees_inside_chi2_band_on_a_linear_simulation():
    """M independent runs of the Dryden model's own process: the final-sample NEES of filter
    and smoother average within the 99 % band of chi^2(3M)/M."""
    rng = np.random.default_rng(7)
    runs, M, r = 60, 300, 0.02
    nf, ns = [], []
    d = discretise("dryden", np.array([THETA["dryden"]]), 0.05, 30.0)
    for _ in range(runs):
        wind, pm = _simulate("dryden", THETA["dryden"], 0.05, M, r, rng)
        fr = kalman_filter(d, pm)
        w, cov = wind_moments(d, fr.xf, fr.Pf)
        nf.append(nees(w[-1:] - wind[-1:], cov[-1:])[0])
        xs, Ps = rts_smoother(d, fr)
        w, cov = wind_moments(d, xs, Ps)
        k = M // 2
        ns.append(nees(w[k : k + 1] - wind[k : k + 1], cov[k : k + 1])[0])
    lo, hi = nees_band(runs, level=0.99)
    assert lo <= np.mean(nf) <= hi  # measured 3.40 (band 2.25-3.88)
    assert lo <= np.mean(ns) <= hi  # measured 3.51


def test_likelihood_tuning_recovers_a_known_process_noise():
    """A random-walk wind of known intensities seen through noisy pseudo-measurements at 10 Hz:
    the likelihood's choice is within a factor 1.6 of each true q (measured 0.86-1.03 x)."""
    rng = np.random.default_rng(11)
    q_true = np.array([0.02, 0.002, 0.05])
    dt, M, r = 0.1, 3000, 0.01
    wind, pm = _simulate("random_walk", q_true, dt, M, r, rng)
    cfg = TuningConfig(models=("random_walk",), start={"random_walk": (1e-3,) * 3})
    res = maximise("random_walk", (1e-3,) * 3, pm, dt, 30.0, Prior(), cfg)
    ratio = np.array(res["theta"]) / q_true
    assert np.all((ratio > 1 / 1.6) & (ratio < 1.6)), ratio
    # The innovation likelihood at the truth is within the chi^2 spread of the maximum.
    d = discretise("random_walk", q_true[None], dt, 30.0)
    ll_true = kalman_filter(d, pm).loglik[0]
    assert 0 <= res["loglik"] - ll_true <= 0.5 * stats.chi2.ppf(0.99, 3)  # measured 0.99


def test_joint_tuning_of_all_models_equals_each_models_own_search():
    """`tune` runs the models' grid passes in one zero-padded filter: the same likelihoods
    and choices as each model searched alone (issue 14; measured |d loglik| <= 3.4e-13, the
    padded matmuls' round-off, and identical theta)."""
    rng = np.random.default_rng(12)
    dt, M, r = 0.1, 300, 0.01
    _, pm = _simulate("integrated_random_walk", np.array([0.01, 0.002, 0.03]), dt, M, r, rng)
    models = ("random_walk", "integrated_random_walk", "dryden")
    start = {m: THETA[m] for m in models}
    cfg = TuningConfig(models=models, start=start, passes=3)
    _, _, table = tune(pm, dt, 30.0, Prior(), cfg)
    for m in models:
        alone = maximise(m, start[m], pm, dt, 30.0, Prior(), cfg)
        assert table[m]["theta"] == alone["theta"]
        assert table[m]["loglik"] == pytest.approx(alone["loglik"], rel=1e-13, abs=1e-9)


def _cfg(**over):
    cfg = conf_yaml("estimator/smoother.yaml")
    cfg["accel_sigma_mps2"] = 0.05
    cfg.update(over)
    return cfg


def test_config_errors_name_the_key():
    sigma = (0.1,) * 12
    with pytest.raises(ConfigError, match="estimator.wind_model"):
        AccelFilterConfig.from_config(_cfg(wind_model="brownian"), sigma)
    with pytest.raises(ConfigError, match="estimator.wind_model"):
        AccelFilterConfig.from_config(_cfg(tune=False), sigma)  # auto needs the likelihood
    with pytest.raises(ConfigError, match=r"estimator.tuning.grid_points"):
        AccelFilterConfig.from_config(_cfg(tuning={**_cfg()["tuning"], "grid_points": 4}), sigma)
    bad = _cfg()
    bad["wind_params"] = {**bad["wind_params"], "dryden": [0.2, 0.2, -1.0, 100.0, 1e-4]}
    with pytest.raises(ConfigError, match=r"wind_params.dryden\[2\]"):
        AccelFilterConfig.from_config(bad, sigma)
    cfg = AccelFilterConfig.from_config(_cfg(wind_model="dryden"), sigma)
    assert cfg.tuning.models == ("dryden",)
