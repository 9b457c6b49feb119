"""Flight plans: parsing and the unflyable-plan errors, the ramped reference, the tracking
metric, a plan flown end to end in case-3 wind meeting the tracking goal, a climb through a
shear."""

from __future__ import annotations

import copy
import json
import math
import re

import numpy as np
import pytest
import yaml

from rotorwind.errors import ConfigError, TrimError
from rotorwind.flight import plan as plan_mod
from rotorwind.flight.log import FlightLog
from rotorwind.flight.plan import PlanLimits, build_reference, parse_plan, tracking
from rotorwind.flight.run import Setup, fly
from rotorwind.paths import CONF_DIR
from rotorwind.tasks.simulate import run
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.params import default_vehicle


def _yaml(rel):
    with open(CONF_DIR / rel) as fh:
        return yaml.safe_load(fh)


BASE = {
    k: _yaml(f"{k}/{v}.yaml")
    for k, v in (
        ("vehicle", "shrouded_fan"),
        ("controller", "lqr"),
        ("sim", "default"),
        ("sensors", "paper"),
    )
}
CASE3_WIND = _yaml("case/case3.yaml")["wind"]
LIMITS = PlanLimits.from_config(BASE["sim"]["plan"])
P = default_vehicle()
MODEL = VehicleModel(P, AnalyticLoads(P))


def pt(t, v, psi=0.0, c=0.0):
    return {"t_s": t, "speed_mps": v, "heading_deg": psi, "climb_mps": c}


def config(plan, duration=10.0, wind=None, sim=None, **case):
    cfg = copy.deepcopy(BASE)
    cfg["case"] = {
        "name": "plan_test",
        "duration_s": duration,
        "altitude_m": 100.0,
        "seed": 7,
        "window_s": [0.0, None],
        "wind": copy.deepcopy(CASE3_WIND if wind is None else wind),
        "plan": plan,
        **case,
    }
    cfg["sim"]["plan"].update(sim or {})
    cfg["progress"] = False
    return cfg


# --------------------------------------------------------------------------- refused plans


TURN = [pt(0, 25.0), pt(2, 25.0), pt(10, 25.0, 45.0)]


@pytest.mark.parametrize(
    ("plan", "key", "reason"),
    [
        ([pt(0, 30.0), pt(10, 50.0)], "case.plan[1].speed_mps", "beyond the 45.0 m/s"),
        ([pt(0, 30.0), pt(5, 30.0), pt(5, 25.0)], "case.plan[2].t_s", "times must increase"),
        ([pt(1, 30.0), pt(5, 30.0)], "case.plan[0].t_s", "first point must be at t = 0"),
        ([pt(0, 30.0), pt(2, 15.0)], "case.plan[1].speed_mps", "-7.5 m/s^2"),
        ([pt(0, 25.0), pt(3, 25.0, 90.0)], "case.plan[1].heading_deg", "30 deg/s"),
        ([pt(0, 30.0), pt(5, 30.0, 0.0, 6.0)], "case.plan[1].climb_mps", "beyond the 5.0"),
        ([pt(0, 30.0), {**pt(5, 30.0), "heading": 3}], "case.plan[1].heading", "unknown key"),
        ([pt(0, 30.0), {"t_s": 5, "speed_mps": 30}], "case.plan[1].heading_deg", "missing"),
        ([], "case.plan", "non-empty list"),
    ],
)
def test_unflyable_plan_is_refused_at_setup(plan, key, reason):
    with pytest.raises(ConfigError, match=re.escape(reason)) as exc:
        Setup.from_config(config(plan))
    assert exc.value.key == key


def test_bank_beyond_the_limit_names_the_point(tmp_path):
    """40 m/s at 14 deg/s banks 39.8 deg (limit 30): refused before anything flies."""
    out = tmp_path / "run"
    with pytest.raises(ConfigError, match=r"bank 39\.8 deg beyond the 30 deg") as exc:
        run(config([pt(0, 40.0), pt(2, 40.0), pt(8, 40.0, 84.0)]), out)
    assert exc.value.key == "case.plan[2]"
    assert not out.exists()


def test_trim_that_does_not_converge_names_the_point(monkeypatch):
    def no_trim(model, fc, altitude, wind):
        if fc.speed < 20.0:
            raise TrimError("did not converge: residual 1e-3 > 1e-8")
        return real(model, fc, altitude, wind)

    real = plan_mod.trim_flight
    monkeypatch.setattr(plan_mod, "trim_flight", no_trim)
    setup = Setup.from_config(config([pt(0, 30.0), pt(5, 30.0), pt(15, 18.0)]))
    with pytest.raises(ConfigError, match="no trim: did not converge") as exc:
        fly(setup, progress=False)
    assert exc.value.key == "case.plan[2]"


def test_case_speed_must_agree_with_the_plan():
    with pytest.raises(ConfigError) as exc:
        Setup.from_config(config([pt(0, 25.0)], speed_mps=30.0))
    assert exc.value.key == "case.speed_mps"
    assert Setup.from_config(config([pt(0, 25.0)], speed_mps=25.0)).case.speed == 25.0


@pytest.mark.parametrize("typo", ["plna", "duraton_s", "wnid"])
def test_unknown_case_key_is_refused_with_its_name(typo):
    cfg = config(TURN)
    cfg["case"][typo] = cfg["case"].pop("plan") if typo == "plna" else 1.0
    with pytest.raises(ConfigError, match="unknown key") as exc:
        Setup.from_config(cfg)
    assert exc.value.key == f"case.{typo}"


# --------------------------------------------------------------------------- the reference


@pytest.fixture(scope="module")
def turn_reference():
    return build_reference(MODEL, parse_plan(TURN), LIMITS, 100.0, lambda h: (1.0, 1.0, -1.0), 45.0)


def test_reference_heading_ramps_linearly_and_trims_sit_on_the_nodes(turn_reference):
    ref = turn_reference
    seg = ref.segments[1]
    assert len(seg.times) == 10  # 45 deg / 5 deg per node + 1
    for t in np.linspace(2.0, 10.0, 17):
        x, _ = ref.at(float(t))
        assert x[5] == pytest.approx(math.radians(45.0 * (t - 2.0) / 8.0), abs=1e-12)
    assert ref.blend_s == 1.0
    for k, t in enumerate(seg.times[:-1]):  # the last node's time starts the hold
        if t < 2.0 + ref.blend_s / 2:
            continue  # blended with the level trim (next test)
        x, u = ref.at(t)
        trim = ref.trims[1][k]
        assert np.allclose(x, trim.state[:9], atol=1e-12) and np.allclose(u, trim.controls)
    # the turn's nodes carry its yaw rate: r = cos(phi) cos(theta) omega
    x, _ = ref.at(6.0)
    omega = math.radians(45.0 / 8.0)
    assert x[8] == pytest.approx(math.cos(x[3]) * math.cos(x[4]) * omega, rel=1e-3)
    # before the turn and after the last point: level trims at headings 0 and 45 deg
    assert ref.at(1.0)[0][8] == 0.0 and ref.at(30.0)[0][5] == pytest.approx(math.radians(45))


def test_reference_blends_from_one_segment_trim_to_the_next(turn_reference):
    """blend_s centred on the turn's start (t = 2 s): at 2 s the reference is the mean of the
    level trim and the turn's first trim, a quarter blend later 1/4 : 3/4 (no step in bank);
    the heading keeps the plan's ramp."""
    ref = turn_reference
    level, turn = ref.segments[0], ref.segments[1]
    for t, f in ((2.0, 0.5), (2.0 + ref.blend_s / 4, 0.75), (2.0 - ref.blend_s / 4, 0.25)):
        x, u = ref.at(t)
        own_x, own_u = ref._segment_at(turn, t)
        want_x = level.x_ref[-1] + f * (own_x - level.x_ref[-1])
        assert np.allclose(np.delete(x, 5), np.delete(want_x, 5), atol=1e-12)
        assert np.allclose(u, level.u_ref[-1] + f * (own_u - level.u_ref[-1]), atol=1e-12)
        assert x[5] == pytest.approx(math.radians(45.0 / 8.0 * max(t - 2.0, 0.0)), abs=1e-15)
    assert math.degrees(turn.x_ref[0][3]) > 10.0  # the bank that is not stepped into
    assert ref.at(2.5)[0][3] == pytest.approx(ref._segment_at(turn, 2.5)[0][3], abs=1e-15)


def test_reference_altitude_integrates_the_climb_rate():
    pts = parse_plan([pt(0, 30.0), pt(5, 30.0), pt(10, 30.0, 0.0, 3.0), pt(20, 30.0, 0.0, 3.0)])
    ref = plan_mod.PlanReference(pts, [], [], 100.0)
    assert ref.altitude(5.0) == 100.0
    assert ref.altitude(10.0) == pytest.approx(100.0 + 0.5 * 3.0 * 5.0)  # ramp 0 -> 3 m/s
    assert ref.altitude(25.0) == pytest.approx(107.5 + 3.0 * 15.0)  # holds 3 m/s after
    assert ref.distance(10.0) == pytest.approx(300.0)


def test_tracking_reads_the_largest_error_after_settling():
    pts = parse_plan([pt(0, 20.0), pt(2, 20.0), pt(4, 22.0, 10.0)])
    ref = plan_mod.PlanReference(pts, [], [], 100.0)
    t = np.linspace(0.0, 10.0, 1001)
    cmd = ref.command(t)
    state, sdot = np.zeros((t.size, 12)), np.zeros((t.size, 12))
    state[:, 0] = cmd[:, 0] + np.where(t > 7.0, 0.3, 0.8)  # 0.3 m/s once settled
    state[:, 5] = cmd[:, 1] + math.radians(2.0)
    sdot[:, 11] = -0.1  # climbing at 0.1 m/s
    (r,) = tracking(ref, t, state, sdot, settle_s=3.0)
    assert r["window_s"] == [7.0, 10.0]
    assert r["max_abs_error"]["speed_mps"] == pytest.approx(0.8)  # t = 7 still in the band
    assert r["max_abs_error"]["heading_deg"] == pytest.approx(2.0)
    assert r["max_abs_error"]["climb_mps"] == pytest.approx(0.1)
    assert r["error_at_end"]["speed_mps"] == pytest.approx(0.8)


# --------------------------------------------------------------------------- flown


def test_a_short_plan_flies_end_to_end_and_meets_the_goal(tmp_path):
    """Slow down 25 -> 22 m/s while turning 30 deg (2-7 s, the turn case's 6 deg/s) in case-3
    wind and turbulence, then hold: speed within 1 m/s and heading within 3 deg from 3 s after
    the ramp (the goal of issue 11)."""
    plan = [pt(0, 25.0), pt(2, 25.0), pt(7, 22.0, 30.0)]
    summary = run(config(plan, duration=14.0, sim={"settle_s": 3.0}), tmp_path)
    (ramp,) = summary["plan"]["ramps"]
    err = ramp["max_abs_error"]
    assert ramp["goal_met"] and ramp["window_s"] == [10.0, 14.0]
    assert err["speed_mps"] == pytest.approx(0.31, abs=0.05)  # measured 0.3060; goal 1 m/s
    assert err["heading_deg"] == pytest.approx(2.21, abs=0.05)  # measured 2.214; goal 3 deg
    assert summary["plan"]["points"][2] == pytest.approx(pt(7.0, 22.0, 30.0), abs=1e-12)
    assert summary["lqr_refreshes"] > 20  # rescheduled along the way (measured 52)
    log = FlightLog.load(tmp_path / "flight.npz")
    assert log.meta["plan"] == summary["plan"]["points"]
    assert json.loads((tmp_path / "summary.json").read_text())["plan"]["ramps"][0]["goal_met"]
    assert (tmp_path / "flight.png").stat().st_size > 10_000


def test_a_climb_flies_through_the_shear_at_its_altitude():
    """The logged wind is the linear shear at the logged altitude: the simulator evaluates the
    wind at the vehicle, not at a fixed height."""
    shear = {"ref_altitude_m": 100.0, "ref_mps": [-2.0, 0.0, 0.0], "gradient_per_s": [-0.05, 0, 0]}
    flight = fly(
        Setup.from_config(config([pt(0, 30.0, 0.0, 3.0)], duration=4.0, wind={"shear": shear})),
        progress=False,
    )
    alt = -flight.log.state_true[:, 11]
    assert alt[-1] - alt[0] > 11.0  # climbed ~12 m in 4 s (measured 11.9)
    expect = -2.0 - 0.05 * (alt - 100.0)
    assert np.max(np.abs(flight.log.wind_true[:, 0] - expect)) < 1e-12
    assert np.all(flight.log.wind_true[:, 1:] == 0.0)
