"""The operating-point schedule in sideslip (issue 11, the crosswind v_g bias).

A steady trim at sideslip beta is the beta = 0 trim turned by beta (the rotor is axisymmetric);
the schedule's body-axis quantities at (V, alpha, beta) against a direct sideslip trim off the
speed nodes; at beta = 0 the terms are bit-identical to the body-axis ones; the network model
with the analytic coefficient set reproduces the analytic moments at a sideslip trim, where the
body-fixed model misses them by what biased the crosswind flights.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from flight_fixtures import conf_yaml

from rotorwind.errors import ConfigError
from rotorwind.estimation.nn_model import NetworkLoads
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.surrogate.schedule import (
    OperatingSchedule,
    ScheduleSpec,
    default_spec,
    delta_of,
    operating_schedule,
    rows_to_body,
    sideslip_trim,
    trim_point,
    turn,
)
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.params import default_vehicle

SPEC_YAML = conf_yaml("schedule/level.yaml")


@pytest.fixture(scope="module")
def params():
    return default_vehicle()


@pytest.fixture(scope="module")
def shipped(params):
    return load_coefficient_set(None, params)


@pytest.fixture(scope="module")
def analytic(params):
    return AnalyticCoefficientSet(params)


def _spec(sideslip):
    return dataclasses.replace(default_spec(), sideslip=sideslip)


@pytest.mark.parametrize(
    ("speed", "climb", "beta_deg"), [(30.0, 0.0, 8.5), (12.0, 0.0, -15.0), (41.0, 3.0, 30.0)]
)
def test_a_sideslip_trim_is_the_level_trim_turned(params, shipped, speed, climb, beta_deg):
    """Same alpha, controls T4 u*, coefficients R6 C, derivatives R6 D T'.  Measured: alpha
    <= 4e-16 rad, controls <= 4e-14 rad, coefficients <= 3e-15, rate derivatives <= 2e-13,
    control derivatives <= 9e-13 (centred-difference round-off)."""
    u_net = shipped.controls_ref.tolist()
    level = trim_point(params, speed, climb, 100.0, u_net, 1e-5)
    b = math.radians(beta_deg)
    side = trim_point(params, speed, climb, 100.0, u_net, 1e-5, beta=b)
    R6, T3, T4 = turn(b)
    assert side.beta == b and level.beta == 0.0
    assert abs(side.alpha - level.alpha) < 1e-14
    np.testing.assert_allclose(side.controls, T4 @ level.controls, rtol=0, atol=1e-12)
    np.testing.assert_allclose(side.coeffs, R6 @ level.coeffs, rtol=0, atol=1e-13)
    np.testing.assert_allclose(side.coeffs_net, R6 @ level.coeffs_net, rtol=0, atol=1e-13)
    np.testing.assert_allclose(side.rate, R6 @ level.rate @ T3.T, rtol=0, atol=2e-12)
    np.testing.assert_allclose(side.control, R6 @ level.control @ T4.T, rtol=0, atol=1e-11)
    # and it is a sideslip: the body cyclic differs from the level trim's by ~ beta dB*
    assert np.abs(side.controls - level.controls).max() > 0.1 * abs(b) * abs(level.controls[1])


def test_sideslip_trim_hits_the_asked_beta(params):
    model = VehicleModel(params, AnalyticLoads(params))
    for speed, beta in ((30.0, 0.15), (1.25, -0.2), (20.0, 1.0)):
        _, (ur, vr, wr), wind = sideslip_trim(model, speed, 0.0, beta, 100.0)
        assert abs(math.atan2(vr, ur) - beta) < 1e-11
        assert abs(math.sqrt(ur * ur + vr * vr + wr * wr) - speed) < 1e-9
        assert wind[0] == 0.0 and wind[2] == 0.0


@pytest.mark.parametrize(
    ("speed", "climb", "beta_deg"),
    [(13.75, 0.0, 9.0), (21.25, 0.0, -12.0), (33.75, 2.0, 6.0), (43.75, -3.0, -20.0)],
)
def test_scheduled_quantities_in_sideslip_match_a_direct_trim(
    params, shipped, speed, climb, beta_deg
):
    """Off the speed nodes and the tabulated climbs, in body axes at the direct trim's own
    (V, alpha, beta).  The errors are the interpolation's in (V, alpha), as at beta = 0
    (tests/test_schedule.py): measured here <= 4e-5 rad controls, 4e-7 rate, 2e-6 control
    derivatives, 1e-5 Delta."""
    spec = default_spec()
    b = math.radians(beta_deg)
    direct = trim_point(params, speed, climb, 100.0, shipped.controls_ref.tolist(), 1e-5, beta=b)
    got = operating_schedule(params, shipped).values(speed, direct.alpha, b)
    ref = {"controls": direct.controls, "delta": delta_of(direct, shipped, spec.delta_against)}
    if climb == 0.0:  # the derivatives are the level trim's (what the loads use)
        ref.update(rate=direct.rate, control=direct.control)
    tols = {"controls": 3e-4, "rate": 3e-6, "control": 3e-5, "delta": 3e-5}
    for name, r in ref.items():
        np.testing.assert_allclose(got[name], r, rtol=0, atol=tols[name], err_msg=name)


def test_body_fixed_schedule_misses_the_sideslip_trim(params, shipped):
    """The old model's body-axis quantities at 30.5 m/s, beta -8.9 deg (the crosswind_5 flight
    of conf/envelope.yaml): measured 0.24 deg of dA, 8.3e-3 on the control derivatives; the
    wind_frame schedule is within 3e-5 there."""
    b = math.radians(-8.9)
    direct = trim_point(params, 30.5, 0.0, 100.0, shipped.controls_ref.tolist(), 1e-5, beta=b)
    old = operating_schedule(params, shipped, _spec("body_fixed")).values(30.5, direct.alpha, b)
    new = operating_schedule(params, shipped, _spec("wind_frame")).values(30.5, direct.alpha, b)
    assert abs(old["controls"][0] - direct.controls[0]) > math.radians(0.2)
    assert np.abs(old["control"] - direct.control).max() > 3e-3
    assert np.abs(new["controls"] - direct.controls).max() < 3e-5
    assert np.abs(new["control"] - direct.control).max() < 3e-5


def _trim_loads_error(params, coefs, schedule, speed, beta):
    """(specific force error (3,) [m/s^2], angular acceleration error (3,) [rad/s^2]) of the
    network model against the analytic one at a direct level trim at sideslip beta."""
    truth = VehicleModel(params, AnalyticLoads(params))
    tr, _, wind = sideslip_trim(truth, speed, 0.0, beta, 100.0)
    xd_t, a_t, _ = truth.evaluate(tr.state, tr.controls, wind)
    model = VehicleModel(params, NetworkLoads(params, coefs, schedule=schedule))
    xd, a, _ = model.evaluate(
        *(torch.tensor(v, dtype=torch.float64) for v in (tr.state, tr.controls, wind))
    )
    return a.numpy() - np.asarray(a_t), xd[6:9].numpy() - np.asarray(xd_t[6:9])


@pytest.mark.parametrize(
    ("speed", "beta_deg", "old_pr"),
    [
        (30.5, -8.9, (0.01220, -0.00971)),
        (17.0, 12.0, (-1.517e-4, 1.659e-4)),
        (40.0, 7.0, (-0.0325, 0.0350)),
    ],
)
def test_sideslip_trim_moments_reproduced_and_the_body_fixed_schedule_not(
    params, analytic, speed, beta_deg, old_pr
):
    """Analytic coefficient set, so only the schedule's structure is tested: wind_frame gives
    the analytic model's accelerations at the sideslip trim (measured <= 1.2e-6 m/s^2 and
    2e-7 rad/s^2 between the nodes, 1e-11 on a node); body_fixed misses p_dot and r_dot by
    `old_pr` [rad/s^2] (measured; at 30.5 m/s, -8.9 deg the crosswind_5 flight's mean error
    +0.0120 / -0.0095, which gave its ~0.067 m/s v_g bias) while its forces stay right."""
    b = math.radians(beta_deg)
    new = operating_schedule(params, analytic, _spec("wind_frame"))
    old = operating_schedule(params, analytic, _spec("body_fixed"))
    f_new, m_new = _trim_loads_error(params, analytic, new, speed, b)
    f_old, m_old = _trim_loads_error(params, analytic, old, speed, b)
    assert np.abs(f_new).max() < 1e-5 and np.abs(m_new).max() < 1e-6, (f_new, m_new)
    assert np.abs(f_old).max() < 1e-5  # the accelerometer model does not see it (VT unbiased)
    np.testing.assert_allclose(m_old[[0, 2]], old_pr, rtol=0.05)


def _random_inputs(n, seed, vr_scale=2.0):
    g = torch.Generator().manual_seed(seed)
    V = 5 + 35 * torch.rand(n, generator=g, dtype=torch.float64)
    alpha = 0.6 * torch.rand(n, generator=g, dtype=torch.float64) - 0.3
    x = 0.05 * torch.randn(n, 7, generator=g, dtype=torch.float64)
    b = vr_scale * torch.randn(n, generator=g, dtype=torch.float64) / V
    return V, alpha, x, (torch.cos(b), torch.sin(b))


@pytest.mark.parametrize("rows", [(0, 1, 2, 3, 4, 5), (0, 1, 2)])
def test_terms_at_zero_sideslip_are_bit_identical_to_the_body_axis_terms(params, shipped, rows):
    sched = operating_schedule(params, shipped)
    V, alpha, x, _ = _random_inputs(300, 3)
    one, zero = torch.ones_like(V), torch.zeros_like(V)
    a0, b0 = sched.terms(V, alpha, x, rows)
    a1, b1 = sched.terms(V, alpha, x, rows, (one, zero))
    assert torch.equal(a0, a1) and torch.equal(b0, b1)
    # hover without a horizontal flow: aero.flow gives (0, 0); the body-axis terms are kept
    a2, b2 = sched.terms(V, alpha, x, rows, (zero, zero))
    assert torch.equal(a0, a2) and torch.equal(b0, b2)
    # below aero.flow's 1e-6 m/s regulariser (c, s) is shorter than 1 but not zero: still the
    # body-axis terms, never a scaled copy of them (c = 0.45 along the flow, |v_h| = eps / 2)
    a3, b3 = sched.terms(V, alpha, x, rows, (0.447 * one, zero))
    assert torch.equal(a0, a3) and torch.equal(b0, b3)


def test_loads_at_zero_sideslip_equal_the_body_fixed_model(params, shipped):
    """A flow with v_r = 0 (beta_h = 0): both sideslip modes give the same loads, to the
    round-off of aero.flow's cos beta_h (its 1e-6 m/s regulariser: 1 - 2e-14 at 5 m/s)."""
    new = NetworkLoads(params, shipped, schedule=operating_schedule(params, shipped))
    old_sched = operating_schedule(params, shipped, _spec("body_fixed"))
    old = NetworkLoads(params, shipped, schedule=old_sched)
    g = torch.Generator().manual_seed(4)
    n = 50
    ur = 5 + 35 * torch.rand(n, generator=g, dtype=torch.float64)
    wr = torch.randn(n, generator=g, dtype=torch.float64)
    rates = 0.1 * torch.randn(3, n, generator=g, dtype=torch.float64)
    u = shipped.controls_ref[:, None] + 0.02 * torch.randn(4, n, generator=g, dtype=torch.float64)
    args = (ur, torch.zeros_like(ur), wr, *rates, *u)
    for a, b in zip(new(*args)[0], old(*args)[0], strict=True):  # N, N m: measured <= 1e-13
        torch.testing.assert_close(a, b, rtol=1e-13, atol=1e-12)


def test_terms_equal_the_wind_frame_linearisation_turned(params, shipped):
    """wind_frame terms = to_body of the body_fixed terms at the inputs turned by -beta_h
    (the definition, through the per-interval product), and the sideslip enters the
    gradients (autograd through the rotation against centred differences)."""
    new = operating_schedule(params, shipped)
    old = operating_schedule(params, shipped, _spec("body_fixed"))
    V, alpha, x, (c, s) = _random_inputs(200, 5)
    xw = torch.stack(
        [
            c * x[:, 0] + s * x[:, 1],
            c * x[:, 1] - s * x[:, 0],
            x[:, 2],
            c * x[:, 3] + s * x[:, 4],
            c * x[:, 4] - s * x[:, 3],
            x[:, 5],
            x[:, 6],
        ],
        -1,
    )
    a_old, b_old = old.terms(V, alpha, xw)
    a_new, b_new = new.terms(V, alpha, x, sideslip=(c, s))
    assert torch.equal(a_new, a_old)
    bx, by, bz, bl, bm, bn = b_old.unbind(-1)
    ref = torch.stack(
        [bx * c - by * s, bx * s + by * c, bz, bl * c - bm * s, bl * s + bm * c, bn], -1
    )
    torch.testing.assert_close(b_new, ref, rtol=0, atol=1e-16)
    beta = torch.atan2(s, c).requires_grad_(True)

    def fn(bb):
        return new.terms(V[:5], alpha[:5], x[:5], sideslip=(torch.cos(bb), torch.sin(bb)))[1]

    assert torch.autograd.gradcheck(fn, (beta[:5].detach().requires_grad_(True),), eps=1e-6)


def test_rows_to_body_needs_whole_pairs():
    y = torch.zeros(3, 2, dtype=torch.float64)
    one = torch.ones(3, dtype=torch.float64)
    with pytest.raises(ValueError, match="turn together"):
        rows_to_body(y, (0, 2), one, 0 * one)


def test_sideslip_key_validation(params, shipped):
    assert ScheduleSpec.from_config(SPEC_YAML).sideslip == "wind_frame"
    for bad in ("rotated", None, 1):
        with pytest.raises(ConfigError) as exc:
            ScheduleSpec.from_config({**SPEC_YAML, "sideslip": bad})
        assert exc.value.key == "schedule.sideslip"
    with pytest.raises(ConfigError) as exc:
        ScheduleSpec.from_config({k: v for k, v in SPEC_YAML.items() if k != "sideslip"})
    assert exc.value.key == "schedule.sideslip"
    table = operating_schedule(params, shipped).table
    with pytest.raises(ConfigError) as exc:
        OperatingSchedule(table, "sideways")
    assert exc.value.key == "schedule.sideslip"
