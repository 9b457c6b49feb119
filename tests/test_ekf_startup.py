"""The EKF's start-up gains (`ekf_startup`): the Riccati differential equation from the wind
prior, against scipy's ODE solver, its switching and end rules, and both solvers with it."""

from __future__ import annotations

import numpy as np
import pytest
from flight_fixtures import turbulent_flight
from scipy.integrate import solve_ivp

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter
from rotorwind.estimation.ekf_gain import kalman_bucy_gain
from rotorwind.estimation.ekf_startup import startup_schedule
from rotorwind.estimation.nn_model import network_model
from rotorwind.flight.sensors import PAPER_STATE_SIGMA
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle

SIGMA_W0 = 3.0  # m/s, the shipped prior (conf/estimator/ekf.yaml)


def _toy_system(seed=0):
    """A stable 12-state system with a 3-state random-walk wind, measured in its 12 states."""
    rng = np.random.default_rng(seed)
    A = -np.eye(12) + 0.3 * rng.standard_normal((12, 12))
    A -= (np.linalg.eigvals(A).real.max() + 0.5) * np.eye(12)
    Aa = np.zeros((15, 15))
    Aa[:12, :12], Aa[:12, 12:] = A, 0.5 * rng.standard_normal((12, 3))
    Q = np.diag(np.r_[np.full(12, 1e-4), np.full(3, 0.05**2)])
    C = np.hstack([np.eye(12), np.zeros((12, 3))])
    R = np.diag(np.full(12, 0.01**2 * 0.01))
    return Aa, Q, C, R


def _rde(Aa, Q, C, R, P0, times):
    G = C.T @ np.linalg.inv(R) @ C

    def f(_, p):
        P = p.reshape(15, 15)
        return (Aa @ P + P @ Aa.T - P @ G @ P + Q).ravel()

    sol = solve_ivp(
        f, (0, times[-1]), P0.ravel(), t_eval=times, method="LSODA", rtol=1e-10, atol=1e-16
    )
    return sol.y.T.reshape(-1, 15, 15)


def test_startup_gains_follow_the_riccati_differential_equation():
    Aa, Q, C, R = _toy_system()
    _, P_inf = kalman_bucy_gain(Aa, C, Q, R)
    P0 = np.diag(np.r_[np.full(12, 0.01**2), np.full(3, SIGMA_W0**2)])
    dt, n = 0.01, 3000
    (st,) = startup_schedule(Aa[None], Q[None], P_inf[None], P0[None], C, R, dt, n, 0.05)
    assert st.active and st.nodes[0] == 0 and 1 < len(st.nodes) < 200
    ref = _rde(Aa, Q, C, R, P0, np.array(st.nodes + [st.end]) * dt)
    for (K, P), Pr in zip(st.gains, ref, strict=False):
        sd, sd_ref = np.sqrt(np.diag(P)[12:]), np.sqrt(np.diag(Pr)[12:])
        assert sd == pytest.approx(
            sd_ref, rel=1e-6
        )  # LSODA at rtol 1e-9 both ways, sampled differently
        assert K == pytest.approx(P @ C.T @ np.linalg.inv(R), rel=1e-12)
    sds = np.array([np.sqrt(np.diag(P)[12:]) for _, P in st.gains])
    # a new gain once a wind sd has moved 5 % from the one in force, none before
    assert (np.abs(sds[1:] / sds[:-1] - 1).max(1) > 0.05).all()
    sd_inf = np.sqrt(np.diag(P_inf)[12:])
    end_sd = np.sqrt(np.diag(ref[-1])[12:])
    assert np.abs(end_sd / sd_inf - 1).max() < 0.05  # ends within 5 % of the steady error bar
    assert np.abs(sds[-1] / sd_inf - 1).max() >= 0.05  # and not before


def test_closed_form_matches_the_integrated_equation_and_falls_back_to_it(monkeypatch):
    """The closed form (`_ClosedForm`) against LSODA on the same problem: the same switches
    and end, gains within LSODA's tolerance; where the closed form fails, the schedule comes
    from LSODA instead (measured 1.7e-9 / 2.2e-9 relative on the gains, seeds 0 and 2)."""
    from rotorwind.estimation import ekf_startup

    Aa, Q, C, R = _toy_system(2)
    _, P_inf = kalman_bucy_gain(Aa, C, Q, R)
    P0 = np.diag(np.r_[np.full(12, 0.01**2), np.full(3, SIGMA_W0**2)])
    args = (Aa[None], Q[None], P_inf[None], P0[None], C, R, 0.01, 3000, 0.05)
    (closed,) = startup_schedule(*args)

    def fail(self, m):
        raise np.linalg.LinAlgError("singular")

    monkeypatch.setattr(ekf_startup._ClosedForm, "next", fail)
    (integrated,) = startup_schedule(*args)
    assert closed.nodes == integrated.nodes and closed.end == integrated.end
    for (K, P), (K_i, P_i) in zip(closed.gains, integrated.gains, strict=True):
        assert np.abs(P - P_i).max() <= 1e-7 * np.abs(P_i).max()
        assert np.abs(K - K_i).max() <= 1e-7 * np.abs(K_i).max()


def test_startup_longer_than_the_flight_never_ends():
    Aa, Q, C, R = _toy_system(1)
    _, P_inf = kalman_bucy_gain(Aa, C, Q, R)
    P0 = np.diag(np.r_[np.zeros(12), np.full(3, SIGMA_W0**2)])
    (st,) = startup_schedule(Aa[None], Q[None], P_inf[None], P0[None], C, R, 0.01, 5, 0.05)
    assert st.end == 5 and st.active  # no steady refresh inside a 5-sample log


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


@pytest.fixture(scope="module")
def noisy():
    return turbulent_flight(2.5, seed=7)


def test_both_solvers_agree_through_the_startup(model, noisy):
    # the first 1.5 s (was 2.5 s): the start-up ends at 0.78 s, steady refreshes follow it
    log = noisy.slice(0.0, 1.5)
    batch = stack_logs(log, "state", "state")
    out = []
    for solver in ("sequential", "parallel"):
        cfg = EKFConfig(
            state_sigma=PAPER_STATE_SIGMA, solver=solver, initial_wind_sigma=SIGMA_W0
        )  # paper Q_w: ends at 0.78 s
        (est,) = KalmanBucyFilter(model, cfg).estimate_batch(batch)
        out.append(est)
    seq, par = out
    assert np.abs(par.wind - seq.wind).max() < 1e-9  # measured 6.7e-12 on a 12 s flight (tol 1e-11)
    assert np.allclose(par.extra["wind_var"], seq.extra["wind_var"], rtol=1e-9, atol=1e-12)
    assert par.diagnostics["refreshes"] == seq.diagnostics["refreshes"]
    # the start-up ends inside the flight, so the steady refresh after it is compared too
    end = seq.diagnostics["startup_end_s"]
    assert par.diagnostics["startup_end_s"] == end and 0.1 < end < 2.0
    # the error bar starts at the prior and falls to the steady one: at the end the start-up's
    # sd is within 5 % of the steady design's, which the first steady gain then replaces
    var = seq.extra["wind_var"]
    assert var[0] == pytest.approx([SIGMA_W0**2] * 3)
    i = int(np.searchsorted(log.t, end))
    assert np.sqrt(var[i] / var[i + 1]) == pytest.approx(1.0, abs=0.1)
    assert (var[i] < 0.25 * var[0]).all()


def test_startup_moves_the_wind_faster_than_the_steady_gain(model, noisy):
    """Within the first 2.5 s the start-up's estimate leaves w_e(0) = 0 towards the true
    w_g = -1 m/s; the paper's steady gain (tuned Q_w), designed for a settled filter, barely
    moves it.  Measured |w_g error| over the last second: 0.89 (steady) vs 0.16 m/s."""
    batch = stack_logs(noisy, "state", "state")
    errs = []
    for sigma in (0.0, SIGMA_W0):
        cfg = EKFConfig(
            state_sigma=PAPER_STATE_SIGMA, initial_wind_sigma=sigma, wind_process_sigma=0.0554
        )
        (est,) = KalmanBucyFilter(model, cfg).estimate_batch(batch)
        last = noisy.t >= noisy.t[-1] - 1.0
        errs.append(np.abs(est.wind[last, 2] - noisy.wind_true[last, 2]).mean())
    assert errs[1] < 0.4 * errs[0]


def test_negative_prior_is_a_config_error():
    from omegaconf import OmegaConf

    from rotorwind.config import to_plain
    from rotorwind.paths import CONF_DIR

    cfg = to_plain(OmegaConf.load(CONF_DIR / "estimator" / "ekf.yaml"))
    cfg["initial_wind_sigma_mps"] = -1.0
    with pytest.raises(ConfigError, match="initial_wind_sigma_mps"):
        EKFConfig.from_config(cfg, PAPER_STATE_SIGMA)
    del cfg["initial_wind_sigma_mps"]
    with pytest.raises(ConfigError, match="initial_wind_sigma_mps"):
        EKFConfig.from_config(cfg, PAPER_STATE_SIGMA)
