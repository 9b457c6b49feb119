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
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError
from rotorwind.estimation.base import stack_logs
from rotorwind.estimation.nn_model import NetworkLoads, network_model
from rotorwind.estimation.vt import VariationalEstimator, VTConfig
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.surrogate.schedule import (
    OperatingSchedule,
    ScheduleSpec,
    ScheduleTable,
    TorchSpline,
    default_spec,
    delta_of,
    operating_schedule,
    trim_point,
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
    return operating_schedule(params, shipped)


@pytest.mark.parametrize(
    ("speed", "climb"),
    [
        (1.25, 0.0),
        (13.75, 0.0),
        (21.25, 0.0),
        (43.75, 0.0),
        (6.25, -2.0),
        (18.0, 3.0),
        (21.25, -1.0),
        (41.25, 3.0),
    ],
)
def test_scheduled_quantities_match_a_direct_trim_off_the_nodes(
    params, shipped, schedule, speed, climb
):
    """Between the speed nodes and the tabulated climbs: the schedule at the direct trim's own
    (V, alpha) against the quantities computed at that trim (scalar derivative path)."""
    spec = default_spec()
    direct = trim_point(params, speed, climb, 100.0, shipped.controls_ref.tolist(), 1e-5)
    got = schedule.values(speed, direct.alpha)
    # Measured (2.5 m/s nodes, 5 climbs up to 5 m/s or 20 deg): worst over 1.25..43.75 m/s and
    # climbs -3..4.5 m/s: 5.2e-4 rad controls, 5.9e-6 rate, 7.1e-5 control derivatives, 5.7e-5
    # Delta, all at 1.25 m/s (hover side); from 6 m/s up < 7e-5, 8e-7, 9e-6, 9e-6.
    tols = (("controls", 2e-3), ("rate", 2e-5), ("control", 3e-4), ("delta", 2e-4))
    if speed > 5:
        tols = (("controls", 3e-4), ("rate", 3e-6), ("control", 3e-5), ("delta", 3e-5))
    ref = {"controls": direct.controls, "delta": delta_of(direct, shipped, spec.delta_against)}
    if climb == 0.0:  # the derivatives are the level trim's (what the loads use)
        ref.update(rate=direct.rate, control=direct.control)
    for name, tol in tols:
        if name in ref:
            np.testing.assert_allclose(got[name], ref[name], rtol=0, atol=tol, err_msg=name)


def test_schedule_at_30_mps_is_the_networks_stored_constants(shipped, schedule):
    """The level 30 m/s node is where the networks' constants were taken: the same numbers."""
    v = schedule.values(30.0)
    assert np.array_equal(v["controls"], shipped.controls_ref.numpy())
    assert np.array_equal(v["rate"], shipped.rotor_rate_derivatives.numpy())
    assert np.array_equal(v["control"], shipped.rotor_control_derivatives.numpy())
    # Delta there is only the networks' own error at that trim (analytic minus NN), < 1e-4
    an = trim_point(default_vehicle(), 30.0, 0.0, 100.0, shipped.controls_ref.tolist(), 1e-5)
    np.testing.assert_allclose(v["delta"], delta_of(an, shipped, "coefficient_set"), atol=1e-15)
    assert np.array_equal(delta_of(an, shipped, "analytic"), np.zeros(6))


def _constant_table(table: ScheduleTable, i: int, delta) -> ScheduleTable:
    """The table with every trim equal to level trim i (and the given Delta): the schedule is
    then that trim's constants at every (V, alpha)."""
    j = table.level
    rep = {}
    for k in ("alpha", "climbs", "controls", "rate", "control"):
        v = getattr(table, k)
        rep[k] = np.broadcast_to(v[i : i + 1, j : j + 1], v.shape).copy()
    rep["delta"] = np.broadcast_to(np.asarray(delta), table.delta.shape).copy()
    return dataclasses.replace(table, **rep)


@pytest.mark.parametrize("sideslip", ["body_fixed", "wind_frame"])
def test_loads_at_constant_30_mps_terms_equal_the_constant_derivative_formula(
    params, shipped, schedule, sideslip
):
    """With the 30 m/s node everywhere the loads are the paper's construction (the model before
    the schedule): body_fixed, to_body(NN - cyc) + D_rate w/Omega + D_ctrl (u - u_ref) + cyc;
    wind_frame, the same linearisation in the wind frame, to_body(NN + D_rate T3' w/Omega +
    D_ctrl (T4' u - u_ref)) (rates and cyclic turned by -beta_h, `schedule.turn`)."""
    i = int(np.flatnonzero(schedule.table.speeds == 30.0)[0])
    table = _constant_table(schedule.table, i, np.zeros(6))
    loads = NetworkLoads(params, shipped, schedule=OperatingSchedule(table, sideslip))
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
    nn = shipped.rotor(f.alpha, f.V / params.rotor.tip_speed)
    if sideslip == "body_fixed":
        cyc = D_c[:, :2] @ u0[:2]
        rot = torch.stack(to_body(*(nn - cyc).unbind(-1), f), -1)
        rot = rot + (rates / params.rotor.omega) @ D_r.T + (u - u0) @ D_c.T + cyc
    else:
        c, s = f.cos_b[:, None], f.sin_b[:, None]
        rates_w = torch.cat(
            [
                c * rates[:, :1] + s * rates[:, 1:2],
                c * rates[:, 1:2] - s * rates[:, :1],
                rates[:, 2:],
            ],
            -1,
        )
        u_w = torch.cat([c * u[:, :1] + s * u[:, 1:2], c * u[:, 1:2] - s * u[:, :1], u[:, 2:]], -1)
        lin = nn + (rates_w / params.rotor.omega) @ D_r.T + (u_w - u0) @ D_c.T
        rot = torch.stack(to_body(*lin.unbind(-1), f), -1)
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


def _terms_direct(s: OperatingSchedule, V, alpha, x, rows):
    """`terms` from the Surface (spline rows gathered per sample, Horner in d_alpha) and loops
    over the offset rows and the derivative entries: the construction before issue 11's speed-up."""
    y, D = s.offsets(V, alpha, extra=tuple(range(len(s.d_rows))))
    cols = [torch.zeros_like(V) for _ in range(2 * len(rows))]
    for c, o in enumerate(s.offset_rows):
        if o % 6 in rows:
            k = (o // 6) * len(rows) + rows.index(o % 6)
            cols[k] = cols[k] + y[..., c]
    for e, (row, j) in enumerate(zip(s.d_rows, s.d_inputs, strict=True)):
        if row in rows:
            k = len(rows) + rows.index(row)
            cols[k] = cols[k] + D[..., e] * x[..., j]
    out = torch.stack(cols, -1)
    return out[..., : len(rows)], out[..., len(rows) :]


@pytest.mark.parametrize("speeds", [(29.0, 29.5), (0.0, 46.0)])  # one interval; all, clamped
@pytest.mark.parametrize("rows", [(0, 1, 2, 3, 4, 5), (0, 1, 2)])
def test_terms_per_interval_product_equals_the_direct_formula(schedule, speeds, rows):
    """Values and gradients (V, alpha, x) of the folded per-interval evaluation against the
    direct one, in one interval and across every interval (grouped path)."""
    g = torch.Generator().manual_seed(2)
    n = 500
    lo, hi = speeds
    V = (lo + (hi - lo) * torch.rand(n, generator=g, dtype=torch.float64)).requires_grad_(True)
    alpha = (0.6 * torch.rand(n, generator=g, dtype=torch.float64) - 0.3).requires_grad_(True)
    x = (0.05 * torch.randn(n, 7, generator=g, dtype=torch.float64)).requires_grad_(True)
    weights = torch.randn(n, 2 * len(rows), generator=g, dtype=torch.float64)
    got = torch.cat(schedule.terms(V, alpha, x, rows), -1)
    ref = torch.cat(_terms_direct(schedule, V, alpha, x, list(rows)), -1)
    # coefficients ~0.1: reordered sums, measured <= 4e-17
    torch.testing.assert_close(got, ref, rtol=0, atol=2e-16)
    g_got = torch.autograd.grad((got * weights).sum(), [V, alpha, x])
    g_ref = torch.autograd.grad((ref * weights).sum(), [V, alpha, x])
    for a, b in zip(g_got, g_ref, strict=True):  # measured <= 8e-16 of the largest
        assert float((a - b).abs().max()) <= 5e-15 * float(b.abs().max())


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
    speeds = torch.tensor([1.0, 8.0, 17.4, 24.99, 30.0, 31.3, 41.0], dtype=torch.float64)
    x = torch.zeros(len(speeds), 12, dtype=torch.float64)
    x[:, 0], x[:, 4] = speeds, -0.01 * speeds
    x[:, 2] = torch.tensor([0.5, -1.0, 2.0, 0.0, 3.0, -2.0, 1.0], dtype=torch.float64)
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
    assert loads.schedule is operating_schedule(params, an)
    # the analytic set's reference controls are the 30 m/s trim, as the networks': Delta is
    # exactly zero there, whichever reference Delta is taken against
    t = loads.schedule.table
    assert np.array_equal(t.delta[list(t.speeds).index(30.0), t.level], np.zeros(6))


def _level_flight(speed, duration, wind):
    """A noise-free level flight at `speed` in a steady wind (the shared test flight)."""
    return short_flight(duration, {"mean_mps": list(wind)}, noise=False, speed=speed)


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


def _trim_residual(params, coefs, schedule, speed, climb):
    """Specific force of the network model minus the analytic model's at a steady climb trim
    (zero rates, the trim's controls) [m/s^2]."""
    from rotorwind.surrogate.schedule import _trim
    from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel

    truth = VehicleModel(params, AnalyticLoads(params))
    tr = _trim(truth, speed, climb, 100.0)
    wind = (0.0, 0.0, climb)
    _, a_true, _ = truth.evaluate(tr.state, tr.controls, wind)
    model = VehicleModel(params, NetworkLoads(params, coefs, schedule=schedule))
    g = model.specific_force(
        torch.tensor(tr.state, dtype=torch.float64),
        torch.tensor(tr.controls, dtype=torch.float64),
        torch.tensor(wind, dtype=torch.float64),
    )
    return g.numpy() - np.asarray(a_true)


@pytest.mark.parametrize(("speed", "climb"), [(18.0, 3.0), (38.0, -3.0), (11.0, 2.0)])
def test_climb_trim_reproduced_and_the_level_only_schedule_is_not(params, speed, climb):
    """Analytic coefficient set: at a climb trim between the nodes the scheduled model gives the
    analytic specific force (measured <= 3e-5 m/s^2, the interpolation between climbs); the
    airspeed-only schedule (climb_points: 1) misses it by 0.005-0.05 m/s^2 (measured on a_z:
    0.0047 at 11 m/s, 2 m/s climb; 0.013 and 0.053 at 20 and 40 m/s, 3 m/s climb), a
    0.03-0.14 m/s wind bias."""
    an = AnalyticCoefficientSet(params)
    full = operating_schedule(params, an)
    level = operating_schedule(params, an, dataclasses.replace(default_spec(), climb_points=1))
    r_full = _trim_residual(params, an, full, speed, climb)
    r_level = _trim_residual(params, an, level, speed, climb)
    assert np.abs(r_full).max() < 1e-4, r_full
    assert np.abs(r_level).max() > 2e-3, r_level


def test_verify_checks_the_schedule_against_direct_trims(params, shipped):
    from rotorwind.surrogate.verify import schedule_errors

    cfg = {
        "speeds_mps": [8.75, 33.75],
        "climbs_mps": [-1.0, 0.0, 2.0],
        "sideslips_deg": [-12.0],
        "target_pct": 0.5,
    }
    rows = schedule_errors(params, shipped, cfg)
    names = ("controls", "delta", "rate", "control")
    assert [r["name"] for r in rows] == [f"schedule.{k}" for k in names] + [
        f"schedule.sideslip.{k}" for k in names
    ]
    # measured at these points: <= 0.02 % of each quantity's max, in sideslip as without
    assert all(r["passed"] and r["max_err_pct"] < 0.1 for r in rows), rows
    strict = schedule_errors(params, shipped, {**cfg, "target_pct": 1e-9})
    assert not any(r["passed"] for r in strict)
    for key, bad in (("speeds_mps", []), ("sideslips_deg", [95.0]), ("sideslips_deg", None)):
        with pytest.raises(ConfigError) as exc:
            schedule_errors(params, shipped, {**cfg, key: bad})
        assert exc.value.key.startswith(f"schedule.{key}")
