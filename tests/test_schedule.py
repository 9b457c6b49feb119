"""Operating-point schedule of the network vehicle model (issue 11, item 1).

Scheduled quantities against a direct trim at off-node speeds, the 30 m/s node against the
shipped networks' stored constants, the loads against the constant-derivative formula, autograd
through the spline, and a level flight off 30 m/s estimated without the old bias.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.nn_model import NetworkLoads, network_model
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.flight.run import Setup, fly
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.surrogate.schedule import (
    OperatingSchedule,
    ScheduleSpec,
    ScheduleTable,
    TorchSpline,
    default_spec,
    node_values,
    operating_schedule,
)
from rotorwind.vehicle.aero import flow, to_body
from rotorwind.vehicle.params import default_vehicle

SPEC_YAML = conf_yaml("schedule/level.yaml")


@pytest.fixture(scope="module")
def params():
    return default_vehicle()


@pytest.fixture(scope="module")
def shipped(params):
    return load_coefficient_set(None, params)


@pytest.fixture(scope="module")
def schedule(params, shipped):
    return operating_schedule(params, shipped.controls_ref.tolist())


@pytest.mark.parametrize("speed", [1.25, 13.75, 21.25, 43.75])
def test_scheduled_quantities_match_a_direct_trim_off_the_nodes(params, shipped, schedule, speed):
    direct = node_values(params, speed, 100.0, shipped.controls_ref.tolist(), 1e-5)
    got = schedule.values(speed)
    # Measured (2.5 m/s nodes): worst over the midpoints 1.25..43.75 m/s 1.1e-5 rad (controls),
    # 5.2e-7 (rate), 1.9e-6 (control derivatives), 1.2e-6 (Delta), at 43.75 m/s.
    for name, tol in (("controls", 5e-5), ("rate", 2e-6), ("control", 1e-5), ("delta", 5e-6)):
        np.testing.assert_allclose(got[name], getattr(direct, name), rtol=0, atol=tol)
    assert got["alpha"] == pytest.approx(direct.alpha, abs=5e-5)


def test_schedule_at_30_mps_is_the_networks_stored_constants(shipped, schedule):
    v = schedule.values(30.0)
    assert np.array_equal(v["controls"], shipped.controls_ref.numpy())
    assert np.array_equal(v["rate"], shipped.rotor_rate_derivatives.numpy())
    assert np.array_equal(v["control"], shipped.rotor_control_derivatives.numpy())
    assert np.array_equal(v["delta"], np.zeros(6))


def _constant_table(table: ScheduleTable, i: int) -> ScheduleTable:
    """The table with every node equal to node i: the spline is then that node's constants."""
    n = len(table.speeds)
    rep = {k: np.repeat(getattr(table, k)[i : i + 1], n, 0) for k in ("alpha", "controls")}
    rep.update({k: np.repeat(getattr(table, k)[i : i + 1], n, 0) for k in ("rate", "control")})
    rep["delta"] = np.repeat(table.delta[i : i + 1], n, 0)
    return dataclasses.replace(table, **rep)


def test_loads_at_constant_30_mps_terms_equal_the_constant_derivative_formula(
    params, shipped, schedule
):
    """With the 30 m/s node everywhere the loads are the paper's construction (the model before
    the schedule): to_body(NN - cyc) + D_rate w/Omega + D_ctrl (u - u_ref) + cyc."""
    i = int(np.flatnonzero(schedule.table.speeds == 30.0)[0])
    loads = NetworkLoads(
        params, shipped, schedule=OperatingSchedule(_constant_table(schedule.table, i))
    )
    g = torch.Generator().manual_seed(0)
    n = 64
    ur = 15 + 20 * torch.rand(n, generator=g, dtype=torch.float64)
    vr, wr = (4 * torch.rand(n, generator=g, dtype=torch.float64) - 2 for _ in range(2))
    rates = 0.2 * torch.randn(n, 3, generator=g, dtype=torch.float64)
    u = shipped.controls_ref + 0.02 * torch.randn(n, 4, generator=g, dtype=torch.float64)
    f = flow(ur, vr, wr)
    D_r, D_c, u0 = (
        shipped.rotor_rate_derivatives,
        shipped.rotor_control_derivatives,
        shipped.controls_ref,
    )
    cyc = D_c[:, :2] @ u0[:2]
    nn = shipped.rotor(f.alpha, f.V / params.rotor.tip_speed) - cyc
    rot = torch.stack(to_body(*nn.unbind(-1), f), -1)
    rot = rot + (rates / params.rotor.omega) @ D_r.T + (u - u0) @ D_c.T + cyc
    got = loads._rotor(f, f.V / params.rotor.tip_speed, rates, u, tuple(range(6)), None)
    scale = torch.tensor([loads.fs] * 3 + [loads.ms] * 3, dtype=torch.float64)
    # in N and N m: round-off of the reordered sums (measured ~1e-12)
    torch.testing.assert_close(got * scale, rot * scale, rtol=0, atol=1e-9)


def test_force_only_path_equals_the_full_loads(params, shipped, schedule):
    model = network_model(params, shipped)
    g = torch.Generator().manual_seed(1)
    x = torch.zeros(40, 12, dtype=torch.float64)
    x[:, 0] = 5 + 35 * torch.rand(40, generator=g, dtype=torch.float64)
    x[:, 2] = torch.randn(40, generator=g, dtype=torch.float64)
    x[:, 4] = -0.3 * torch.rand(40, generator=g, dtype=torch.float64)
    x[:, 6:9] = 0.1 * torch.randn(40, 3, generator=g, dtype=torch.float64)
    u = shipped.controls_ref + 0.02 * torch.randn(40, 4, generator=g, dtype=torch.float64)
    w = torch.randn(40, 3, generator=g, dtype=torch.float64)
    _, accel, _ = model.evaluate(x, u, w)
    torch.testing.assert_close(model.specific_force(x, u, w), accel, rtol=0, atol=1e-12)


def test_spline_matches_scipy_and_its_derivative():
    from scipy.interpolate import CubicSpline

    x = np.array([0.0, 2.5, 5.0, 10.0, 20.0, 45.0])
    y = np.stack([np.sin(x / 7), np.cos(x / 11) * x], 1)
    sp = TorchSpline(x, y)
    v = torch.linspace(0.0, 45.0, 181, dtype=torch.float64).requires_grad_(True)
    out = sp(v)
    ref = CubicSpline(x, y, axis=0, bc_type="not-a-knot")
    np.testing.assert_allclose(out.detach().numpy(), ref(v.detach().numpy()), rtol=0, atol=1e-12)
    (grad,) = torch.autograd.grad(out[:, 1].sum(), v)
    np.testing.assert_allclose(grad.numpy(), ref(v.detach().numpy(), 1)[:, 1], atol=1e-12)
    # at a knot the interval that starts there is taken: the node value comes back exactly
    assert float(sp(torch.tensor(10.0, dtype=torch.float64))[1]) == y[3, 1]


def test_g_nn_gradcheck_through_the_interpolation(params, shipped):
    """Airspeeds across several spline intervals (and near the 30 m/s knot)."""
    model = network_model(params, shipped)
    speeds = torch.tensor([8.0, 17.4, 24.99, 30.0, 31.3, 41.0], dtype=torch.float64)
    x = torch.zeros(len(speeds), 12, dtype=torch.float64)
    x[:, 0], x[:, 4] = speeds, -0.01 * speeds
    u = shipped.controls_ref.expand(len(speeds), 4).clone()
    w = torch.tensor([[0.7, -0.4, 0.9]], dtype=torch.float64).repeat(len(speeds), 1)
    w.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda ww: model.specific_force(x, u, ww), (w,), eps=1e-6, atol=1e-6, rtol=1e-5
    )


def test_schedule_spec_validation():
    assert ScheduleSpec.from_config(SPEC_YAML) == default_spec()
    for bad, key in (
        ({**SPEC_YAML, "speeds_mps": [0.0, 10.0, 5.0, 45.0]}, "schedule.speeds_mps"),
        ({**SPEC_YAML, "speeds_mps": [5.0, 10.0, 20.0, 45.0]}, "schedule.speeds_mps"),
        ({**SPEC_YAML, "speeds_mps": [0.0, "x", 20.0, 45.0]}, "schedule.speeds_mps[1]"),
        ({**SPEC_YAML, "derivative_step": 0.0}, "schedule.derivative_step"),
        ({k: v for k, v in SPEC_YAML.items() if k != "altitude_m"}, "schedule.altitude_m"),
    ):
        with pytest.raises(ConfigError) as exc:
            ScheduleSpec.from_config(bad)
        assert exc.value.key == key


def test_analytic_coefficient_set_uses_the_same_schedule(params):
    an = AnalyticCoefficientSet(params)
    loads = NetworkLoads(params, an)
    assert loads.schedule is operating_schedule(params, an.controls_ref.tolist())
    # the analytic set's reference controls are the 30 m/s trim, as the networks'
    assert loads.schedule.table.delta[list(loads.schedule.table.speeds).index(30.0)].max() == 0


def _level_flight(speed, duration, wind):
    sensors = {
        k: (0.0 if k != "vt_uses_true_state" else v)
        for k, v in conf_yaml("sensors/paper.yaml").items()
    }
    case = {
        "name": "test",
        "duration_s": duration,
        "speed_mps": speed,
        "altitude_m": 100.0,
        "seed": 0,
        "window_s": [0.0, duration],
        "wind": {"mean_mps": list(wind)},
    }
    cfg = {
        "vehicle": conf_yaml("vehicle/shrouded_fan.yaml"),
        "controller": conf_yaml("controller/lqr.yaml"),
        "sim": conf_yaml("sim/default.yaml"),
        "sensors": sensors,
        "case": case,
    }
    return fly(Setup.from_config(cfg), progress=False).log


@pytest.mark.slow
def test_level_flight_at_18_mps_estimated_without_bias(params, shipped):
    """A steady 3-D wind at 18 m/s (off every design point), noise-free: the VT's mean over the
    last 4 s.  With the 30 m/s constants the bias was ~0.5 m/s on u_g; scheduled, measured
    (-0.005, -0.001, -0.011) m/s."""
    wind = np.array([1.0, 1.0, -1.0])
    log = _level_flight(18.0, 8.0, wind)
    est = VariationalEstimator(network_model(params, shipped), VTConfig())
    (e,) = est.estimate_batch(stack_logs(log, "state_true", "accel"))
    err = e.wind[e.t >= 4.0].mean(0) - wind
    assert np.abs(err).max() < 0.03, err
