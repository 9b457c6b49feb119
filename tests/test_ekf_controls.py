"""The EKF's controls between log samples and its airspeed-dependent wind process noise.

- `stage_controls`: the closed forms of both rules;
- on a flight plan's corner (where the closed loop moves the controls fastest) one RK4 step of
  the simulator's own model from the logged true state, with the logged controls interpolated
  linearly, lands on the next logged state several times closer than with the controls held;
- both solvers agree with the linear rule and an airspeed-scaled wind process noise;
- q(V): its closed form and floor, and the design airspeed |v_b - R_bi w|.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError
from rotorwind.estimation import ekf_model
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter
from rotorwind.estimation.nn_model import network_model
from rotorwind.flight.sensors import PAPER_STATE_SIGMA
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.params import default_vehicle

STEADY_WIND = {"mean_mps": [1.0, -0.5, 0.3]}  # m/s, NED, no turbulence: the wind is exact


def _plan_flight(noise: bool, duration: float = 4.0):
    """30 m/s, a deceleration to 27 m/s over 1-2.5 s (two corners, each blended over +-0.5 s),
    steady wind; `duration` [s]."""
    plan = [
        {"t_s": t, "speed_mps": v, "heading_deg": 0.0, "climb_mps": 0.0}
        for t, v in ((0.0, 30.0), (1.0, 30.0), (2.5, 27.0))
    ]
    return short_flight(duration, copy.deepcopy(STEADY_WIND), noise=noise, seed=3, plan=plan)


@pytest.fixture(scope="module")
def calm_plan():
    return _plan_flight(noise=False)


def test_stage_controls_closed_forms():
    u0, u1 = np.array([1.0, 2.0, 3.0, 4.0]), np.array([3.0, 2.0, 1.0, 0.0])
    for a, b in zip(ekf_model.stage_controls(u0, u1, "hold"), (u0, u0, u0), strict=True):
        np.testing.assert_array_equal(a, b)
    start, mid, end = ekf_model.stage_controls(u0, u1, "linear")
    np.testing.assert_array_equal(start, u0)
    np.testing.assert_array_equal(mid, [2.0, 2.0, 2.0, 2.0])
    np.testing.assert_array_equal(end, u1)
    with pytest.raises(ConfigError, match="estimator.control_interpolation"):
        EKFConfig.from_config(
            {**conf_yaml("estimator/ekf.yaml"), "control_interpolation": "cubic"},
            PAPER_STATE_SIGMA,
        )


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("wind_process_speed_exponent", -1.0),
        ("wind_process_ref_speed_mps", 0.0),
        ("wind_process_min_speed_mps", -5.0),
        ("wind_process_ref_speed_mps", "fast"),
    ],
)
def test_speed_scaling_keys_refused(key, value):
    with pytest.raises(ConfigError, match=f"estimator.{key}"):
        EKFConfig.from_config({**conf_yaml("estimator/ekf.yaml"), key: value}, PAPER_STATE_SIGMA)


def _one_step_errors(log, mode):
    """Per sample, |RK4 step of the simulator's model from x_n - x_n+1| over u v w p q r."""
    params = default_vehicle()
    model = VehicleModel(params, AnalyticLoads(params))
    x = torch.as_tensor(log.state_true[:-1])
    u = torch.as_tensor(log.controls)
    w = torch.as_tensor(log.wind_true[:-1])
    dt = float(log.t[1] - log.t[0])
    u0, um, u1 = ekf_model.stage_controls(u[:-1], u[1:], mode)
    k1 = model.rhs(x, u0, w)
    k2 = model.rhs(x + dt / 2 * k1, um, w)
    k3 = model.rhs(x + dt / 2 * k2, um, w)
    k4 = model.rhs(x + dt * k3, u1, w)
    pred = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return np.abs(pred.numpy() - log.state_true[1:])[:, list(range(3)) + [6, 7, 8]]


def test_linear_controls_follow_the_closed_loop(calm_plan):
    hold = _one_step_errors(calm_plan, "hold")
    linear = _one_step_errors(calm_plan, "linear")
    # Worst one-step velocity and rate errors over the flight: at the reference's blended
    # corners (0.5 s either side of the plan points at 1 and 2.5 s), where a rate reference
    # steps and the closed loop moves the controls fastest.  Measured: velocities 3.27e-3 ->
    # 5.03e-4 m/s, rates 3.77e-3 -> 7.72e-4 rad/s (what is left: the control steps at the
    # corners themselves and Gamma's rescheduling between the 200 Hz steps).
    assert linear[:, :3].max() < 0.25 * hold[:, :3].max()
    assert linear[:, 3:].max() < 0.3 * hold[:, 3:].max()
    # before the first corner the flight is the trim in steady wind: both rules exact
    # (measured 2e-17 and 4e-17)
    steady = calm_plan.t[:-1] < 0.45
    assert linear[steady].max() < 1e-12
    assert hold[steady].max() < 1e-12


def test_solvers_agree_with_linear_controls_and_scaled_process_noise():
    log = _plan_flight(noise=True, duration=1.6)  # through the first corner's blend (0.5-1.5 s)
    params = default_vehicle()
    model = network_model(params, load_coefficient_set(None, params))
    batch = stack_logs([log], "state", "state")
    out = []
    for solver in ("sequential", "parallel"):
        cfg = EKFConfig(
            state_sigma=PAPER_STATE_SIGMA,
            solver=solver,
            control_interpolation="linear",
            wind_process_exponent=1.0,
            wind_process_sigma=0.0554,
            refresh_noise_floor=0.0,  # the paper's rule: a refresh every few noisy samples
        )
        (est,) = KalmanBucyFilter(model, cfg).estimate_batch(batch)
        out.append(est.wind)
        refreshes = est.diagnostics["refreshes"]
        # its P is not a calibrated error bar (README): estimate.json says so
        assert est.diagnostics["error_bar"].startswith("none")
    # measured 3.9e-13 m/s on a 12 s envelope flight (tol 1e-11)
    np.testing.assert_allclose(out[0], out[1], atol=1e-9, rtol=0)
    # every refresh redesigns q(V) at its own airspeed (measured 140 refreshes in 1.6 s)
    assert refreshes >= 50


def test_wind_intensity_closed_form():
    cfg = EKFConfig(
        state_sigma=PAPER_STATE_SIGMA,
        wind_process_sigma=0.5,
        wind_process_exponent=1.0,
        wind_process_ref_speed=30.0,
        wind_process_min_speed=10.0,
    )
    q = ekf_model.wind_intensity(cfg, np.array([0.0, 5.0, 10.0, 30.0, 45.0]))
    np.testing.assert_allclose(q, 0.25 * np.array([1 / 3, 1 / 3, 1 / 3, 1.0, 1.5]), rtol=1e-15)
    paper = EKFConfig(state_sigma=PAPER_STATE_SIGMA, wind_process_sigma=0.5)
    np.testing.assert_allclose(ekf_model.wind_intensity(paper, [3.0, 44.0]), 0.25, rtol=1e-15)
    H = np.random.default_rng(0).normal(size=(2, 12, 3))
    Q = ekf_model.process_noise(H, cfg, np.array([30.0, 45.0]))
    np.testing.assert_allclose(np.diagonal(Q[:, 12:, 12:], axis1=1, axis2=2)[:, 0], [0.25, 0.375])
    assert np.all(Q[:, 12:, :12] == 0)


def test_design_airspeed():
    x = np.zeros((2, 12))
    x[:, 0] = 30.0
    x[1, 4] = 0.2  # pitched up 0.2 rad
    w = np.array([[3.0, 0.0, 0.0], [0.0, 0.0, 2.0]])  # NED
    V = ekf_model.airspeed(x, w)
    # a 3 m/s tailwind along the body x axis; a 2 m/s downdraft seen in pitched body axes
    rel = np.array([30.0 + 2.0 * np.sin(0.2), 0.0, -2.0 * np.cos(0.2)])
    np.testing.assert_allclose(V, [27.0, np.linalg.norm(rel)], rtol=1e-14)
    # the filter's design speed: that airspeed where q depends on it, V_ref (q = sigma_w^2)
    # where it does not (exponent 0: nothing to compute at every gain design)
    params = default_vehicle()
    model = network_model(params, load_coefficient_set(None, params))
    scaled = EKFConfig(state_sigma=PAPER_STATE_SIGMA, wind_process_exponent=1.0)
    np.testing.assert_array_equal(KalmanBucyFilter(model, scaled).design_speed(x, w), V)
    paper = KalmanBucyFilter(model, EKFConfig(state_sigma=PAPER_STATE_SIGMA))
    np.testing.assert_array_equal(paper.design_speed(x, w), [30.0, 30.0])
