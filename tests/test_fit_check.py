"""Bias alarm (issue 11 item 6): the statistic under the null, and the alarm on real flights."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml
from scipy import stats

from rotorwind.errors import ConfigError
from rotorwind.estimation import fit_check as fc
from rotorwind.estimation.factory import build_estimator, coefficient_set, estimate
from rotorwind.flight.run import Setup, fly
from rotorwind.flight.sensors import SensorNoise
from rotorwind.vehicle.params import VehicleParams

B = np.array([[-0.3, 0.0, 0.05], [0.0, -0.2, 0.0], [0.1, 0.0, -0.8]])  # dg/dv_rel [1/s]
C_RATE = np.array([[0.0, 0.05, 0.0], [0.08, 0.0, -0.1], [0.0, 0.02, 0.0]])  # [rad/(m s)]
D_RATE = np.diag([-2.0, -3.0, -0.5])  # rate damping [1/s]


class LinearModel:
    """A vehicle model linear in the relative velocity: g = B (v - w) + u[:3];
    velocity rows = g; rate rows = C (v - w) + D omega + x[9:12] (the forcing is carried in
    the position columns, which have no noise here)."""

    def evaluate(self, x, u, w):
        rel = x[:, :3] - w
        g = rel @ torch.as_tensor(B).T + u[:, :3]
        xdot = torch.zeros_like(x)
        xdot[:, :3] = g
        xdot[:, 6:9] = (
            rel @ torch.as_tensor(C_RATE).T + x[:, 6:9] @ torch.as_tensor(D_RATE).T + x[:, 9:12]
        )
        return xdot, g, {}


def linear_log(rng, duration=200.0, dt=0.01, rate_bias=0.0):
    """(t, state_true, controls, accel_true, wind) consistent with LinearModel to round-off;
    rate_bias [rad/s^2] is a moment error of the model (0: the null)."""
    t = np.arange(0.0, duration + dt / 2, dt)
    om = 2 * np.pi * np.array([0.05, 0.08, 0.11])
    ph = rng.uniform(0, 2 * np.pi, 3)
    v = 30.0 * np.eye(3)[0] + np.sin(np.outer(t, om) + ph)
    vd = om * np.cos(np.outer(t, om) + ph)
    wr = 0.1 * np.cos(np.outer(t, om) + ph)
    wrd = -0.1 * om * np.sin(np.outer(t, om) + ph)
    wind = np.array([1.0, 1.0, -1.0]) + np.cos(np.outer(t, om[::-1]))
    state = np.zeros((t.size, 12))
    state[:, :3], state[:, 6:9] = v, wr
    accel = vd
    controls = np.zeros((t.size, 4))
    controls[:, :3] = accel - (v - wind) @ B.T
    # the forcing makes omega_dot = C (v - w) + D omega + forcing hold exactly
    state[:, 9:12] = wrd - (v - wind) @ C_RATE.T - wr @ D_RATE.T + rate_bias
    return t, state, controls, accel, wind


SIGMA = (0.1, 0.1, 0.1, 0.0, 0.0, 0.0, 0.03, 0.03, 0.03, 0.0, 0.0, 0.0)
NULL_CFG = fc.FitCheckConfig(window_s=10.0, start_s=0.0, false_alarm=1e-3, floor=(0.0, 0.0, 0.0))


def noisy(rng, state, accel, accel_sigma=0.05):
    """The log's measured (state, accel): white noise of SIGMA and accel_sigma."""
    state = state + rng.standard_normal(state.shape) * SIGMA
    return state, accel + accel_sigma * rng.standard_normal(accel.shape)


def null_z(seeds, wind_offset=0.0):
    """All window z values of the linear model's correct logs (channel -> array)."""
    out = {}
    for seed in seeds:
        rng = np.random.default_rng(seed)
        t, x, u, a, w = linear_log(rng)
        xm, am = noisy(rng, x, a)
        fit = fc.check_fit(LinearModel(), t, xm, u, am, w + wind_offset, SIGMA, 0.05, NULL_CFG)
        for row in fit["windows"]:
            out.setdefault(row["channel"], []).append(row["z"])
    return {k: np.array(v) for k, v in out.items()}


def test_null_distribution_is_standard_normal():
    # 8 logs x 20 windows = 160 z per channel, 1440 in all; measured: pooled mean 0.011, std
    # 1.008, KS p = 0.57, per-channel std 0.88-1.09
    z = null_z(range(8))
    pooled = np.concatenate(list(z.values()))
    assert pooled.size == 9 * 8 * 20
    assert abs(pooled.mean()) < 4 / np.sqrt(pooled.size)
    assert 0.93 < pooled.std() < 1.07
    assert stats.kstest(pooled, "norm").pvalue > 1e-3
    for name, values in z.items():  # each channel's SE is right, not only on average
        assert 0.75 < values.std() < 1.25, name


def test_estimator_wind_error_does_not_show_in_state_channels():
    # a 0.3 m/s wind error (an estimator's own error, not a model error): the accelerometer
    # channels see it (measured min |z| 38), the state channels, taken at the accelerometer-fitted
    # wind, keep their null spread (measured std 0.99, max |z| 2.9)
    z = null_z(range(3), wind_offset=0.3)
    assert np.abs(z["accel_x"]).min() > 20
    state = np.concatenate([z[n] for n in ("u_dot", "v_dot", "w_dot", "p_dot", "q_dot", "r_dot")])
    assert 0.85 < state.std() < 1.15 and np.abs(state).max() < 5


def test_false_alarm_rate_below_bound():
    # the Bonferroni bound: at false_alarm = 0.2 a correct log fires at most 20 % of the time
    cfg = dataclasses.replace(NULL_CFG, false_alarm=0.2)
    fired = 0
    for seed in range(20):
        rng = np.random.default_rng(100 + seed)
        t, x, u, a, w = linear_log(rng, duration=60.0)
        xm, am = noisy(rng, x, a)
        fired += fc.check_fit(LinearModel(), t, xm, u, am, w, SIGMA, 0.05, cfg)["alarm"]
    assert fired <= 8  # binomial(20, 0.2): P(> 8) = 0.01; measured 5


def test_moment_error_fires_on_its_channel():
    # 0.02 rad/s^2 moment error: 4.7 SE of a 10 s window's rate channel (SE 0.0042)
    rng = np.random.default_rng(5)
    t, x, u, a, w = linear_log(rng, duration=60.0, rate_bias=0.02)
    xm, am = noisy(rng, x, a)
    fit = fc.check_fit(LinearModel(), t, xm, u, am, w, SIGMA, 0.05, NULL_CFG)
    assert fit["alarm"] and fit["worst"]["channel"] in ("p_dot", "q_dot", "r_dot")
    assert fit["worst"]["residual"] == pytest.approx(-0.02, abs=0.015)  # measured -0.029, |z| 6.3


def test_threshold_closed_form():
    assert fc.z_threshold(0.05, 1) == pytest.approx(1.959964, abs=1e-6)
    assert fc.z_threshold(1e-3, 18) == pytest.approx(stats.norm.isf(1e-3 / 36))


def test_config_errors_name_the_key():
    good = conf_yaml("fit_check/default.yaml")
    fc.FitCheckConfig.from_config(good)
    with pytest.raises(ConfigError, match="fit_check.floor.rate_radps2"):
        fc.FitCheckConfig.from_config({**good, "floor": {**good["floor"], "rate_radps2": -1}})
    with pytest.raises(ConfigError, match="fit_check.window_s"):
        fc.FitCheckConfig.from_config({**good, "window_s": 0})


def _level_state(n: int, speed: float, psi: float) -> np.ndarray:
    x = np.zeros((n, 12))
    x[:, 0], x[:, 5] = speed, psi
    return x


def test_sideslip_closed_form_and_warning():
    """Flying north at 30 m/s over ground in a 5 m/s east wind: air-relative v = -5 m/s, so
    beta = asin(-5 / sqrt(925)) = -9.46 deg: inside the shipped 30 deg, beyond a 3 deg limit
    (flagged, with a message); the same wind from ahead (heading east) has no sideslip."""
    t = np.arange(200) * 0.1
    wind = np.tile([0.0, 5.0, 0.0], (200, 1))
    cfg = fc.FitCheckConfig(start_s=0.0, max_sideslip_deg=3.0)
    cross = fc.sideslip(_level_state(200, 30.0, 0.0), wind, t, cfg)
    assert cross["mean_abs_deg"] == pytest.approx(np.degrees(np.arcsin(5 / np.sqrt(925))), 1e-12)
    assert cross["exceeded"] and "9.5 deg" in cross["message"]
    shipped = fc.sideslip(_level_state(200, 30.0, 0.0), wind, t, fc.FitCheckConfig(start_s=0.0))
    assert not shipped["exceeded"] and shipped["limit_deg"] == 30.0
    head = fc.sideslip(_level_state(200, 30.0, np.pi / 2), wind, t, cfg)
    assert head["mean_abs_deg"] == pytest.approx(0.0, abs=1e-12) and not head["exceeded"]
    # hover: no airspeed to define beta on, nothing flagged
    hover = fc.sideslip(_level_state(200, 0.0, 0.0), wind * 0.0, t, cfg)
    assert hover["mean_abs_deg"] is None and not hover["exceeded"]


def test_sideslip_limit_config_error():
    good = conf_yaml("fit_check/default.yaml")
    assert fc.FitCheckConfig.from_config(good).max_sideslip_deg == 30.0
    with pytest.raises(ConfigError, match="fit_check.max_sideslip_deg"):
        fc.FitCheckConfig.from_config({**good, "max_sideslip_deg": -1.0})


# ------------------------------------------------------------------ the shrouded fan, VT
def wrong_mass_flight(mass_factor: float, seed: int = 21, duration: float = 15.0):
    """Case-3 wind, 30 m/s, the paper's noise; the truth flown with mass * mass_factor."""
    vehicle = conf_yaml("vehicle/shrouded_fan.yaml")
    vehicle["mass_kg"] *= mass_factor
    case = {
        "name": "fit_check",
        "duration_s": duration,
        "speed_mps": 30.0,
        "altitude_m": 100.0,
        "seed": seed,
        "window_s": [0.0, duration],
        "wind": conf_yaml("case/case3.yaml")["wind"],
    }
    cfg = {
        "vehicle": vehicle,
        "controller": conf_yaml("controller/lqr.yaml"),
        "sim": conf_yaml("sim/default.yaml"),
        "sensors": conf_yaml("sensors/paper.yaml"),
        "case": case,
    }
    return fly(Setup.from_config(cfg), progress=False).log


@pytest.fixture(scope="module")
def vt_fits():
    params = VehicleParams.from_config(conf_yaml("vehicle/shrouded_fan.yaml"))
    sensors = SensorNoise.from_config(conf_yaml("sensors/paper.yaml"))
    est_cfg = {**conf_yaml("estimator/vt.yaml"), "accel_sigma_mps2": 0.05, "use_true_state": True}
    estimator = build_estimator(est_cfg, params, sensors, coefficient_set("networks", params))
    out = {}
    for factor in (1.0, 1.1):
        log = wrong_mass_flight(factor)
        (est,) = estimate(estimator, log)
        out[factor] = fc.model_fit(estimator, log, est, sensors)
    return out


@pytest.mark.slow
def test_alarm_silent_on_correct_log(vt_fits):
    fit = vt_fits[1.0]
    assert fit["fits"] and not fit["alarm"]
    assert fit["max_abs_z"] < 1.0  # measured 0.12 (q_dot -0.0012 rad/s^2)


@pytest.mark.slow
def test_alarm_fires_on_wrong_mass(vt_fits, caplog):
    fit = vt_fits[1.1]
    assert fit["alarm"] and fit["worst"]["channel"] == "q_dot"
    # the wind absorbs the force error (accelerometer fitted), the pitching moment does not:
    # measured q_dot residual 0.310 rad/s^2, |z| 30.5 (0.31 on 30 s flights of seeds 11, 12);
    # the accelerometer residual stays at 0.0021 m/s^2
    assert fit["worst"]["residual"] == pytest.approx(0.31, rel=0.2)
    assert fit["channels"]["accel_z"]["max_abs_residual"] < 0.01
    fc.warn_if_unfit(fit, "VT")
    lines = [r for r in caplog.records if r.levelname == "WARNING"]
    assert len(lines) == 1 and "does not fit" in lines[0].getMessage()
    assert "\n" not in lines[0].getMessage()
