"""Closed-loop simulator (RK4 + LQR + wind), the flight envelope, reproducibility, the log,
and the `simulate` task/script with Hydra configs and their validation."""

from __future__ import annotations

import copy
import json
import logging
import math

import numpy as np
import pytest
import yaml
from hydra import compose, initialize_config_dir
from hydra.errors import MissingConfigException
from scripts_runner import run_script

from rotorwind.config import to_plain as to_plain_cfg
from rotorwind.errors import ConfigError, EnvelopeError
from rotorwind.flight.cases import Case, fit_to_duration
from rotorwind.flight.lqr import LQRConfig, StabilityAugmentation
from rotorwind.flight.run import Setup, fly
from rotorwind.flight.simulate import SimConfig, simulate
from rotorwind.flight.wind import SinusoidWind, StepWind
from rotorwind.paths import CONF_DIR
from rotorwind.tasks.simulate import run
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.trim import trim_level

STATES_BUT_X = [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11]  # x grows with the ground speed


def _yaml(rel):
    with open(CONF_DIR / rel) as fh:
        return yaml.safe_load(fh)


BASE = {
    "vehicle": _yaml("vehicle/shrouded_fan.yaml"),
    "controller": _yaml("controller/lqr.yaml"),
    "sim": _yaml("sim/default.yaml"),
    "sensors": _yaml("sensors/paper.yaml"),
}


def config(case="case1", duration=None, wind="keep", sim=None, controller=None, seed=None):
    """Plain config dict from the shipped YAML files, with a few edits."""
    cfg = copy.deepcopy(BASE)
    cfg["case"] = _yaml(f"case/{case}.yaml")
    if duration is not None:
        cfg["case"]["duration_s"] = duration
        cfg["case"]["window_s"] = [0.0, duration]
    if wind != "keep":
        cfg["case"]["wind"] = wind
    if seed is not None:
        cfg["case"]["seed"] = seed
    cfg["sim"].update(sim or {})
    cfg["controller"].update(controller or {})
    return cfg


def compose_cfg(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("simulate", overrides=overrides)


SHORT = ["case=case1", "case.duration_s=2.0", "case.window_s=[0.0,2.0]", "progress=false"]


@pytest.fixture(scope="module")
def still_flight():
    """Case 1 without its gust, 3 s."""
    return fly(Setup.from_config(config(duration=3.0, wind={})), progress=False)


@pytest.fixture(scope="module")
def gust_flight():
    """Case 1 as shipped (1 m/s updraft at t = 5 s), shortened to 7 s by its duration_s alone
    (the window [0, null] follows the duration)."""
    cfg = config()
    cfg["case"]["duration_s"] = 7.0
    return fly(Setup.from_config(cfg), progress=False)


@pytest.fixture(scope="module")
def vehicle():
    P = default_vehicle()
    model = VehicleModel(P, AnalyticLoads(P))
    trim = trim_level(model, 30.0)
    lqr = LQRConfig.from_config(BASE["controller"], 30.0)
    return model, trim, lqr


# --------------------------------------------------------------------------- flights


def test_still_air_flight_stays_trimmed(still_flight):
    """No wind: the trimmed vehicle under the LQR flies level north at 30 m/s; every state
    stays at trim to < 1e-6 and x = 30 t; no gain refresh."""
    r, trim = still_flight.result, still_flight.trim
    assert r.t.shape == (301,) and r.t[-1] == pytest.approx(3.0)
    assert np.allclose(np.diff(r.t), 0.01)
    drift = np.abs(r.state[:, STATES_BUT_X] - np.asarray(trim.state)[STATES_BUT_X]).max()
    assert drift < 1e-6
    np.testing.assert_allclose(r.state[:, 9], 30.0 * r.t, atol=1e-6)
    np.testing.assert_allclose(
        r.controls, np.broadcast_to(trim.controls, r.controls.shape), atol=1e-9
    )
    assert np.all(r.wind == 0.0)
    assert r.refreshes == 0
    assert np.abs(r.state_dot[:, STATES_BUT_X]).max() < 1e-6


def test_step_gust_moves_the_vehicle_and_it_climbs(gust_flight):
    """Case 1 updraft (wg = -1 m/s from t = 5 s): nothing happens before the step; after it
    the attitude responds, the vehicle climbs (altitude is not held, MODELING.md s.6), and it
    stays in the envelope."""
    r, trim = gust_flight.result, gust_flight.trim
    before, after = r.t < 5.0, r.t >= 5.0
    np.testing.assert_array_equal(r.wind[before], 0.0)
    np.testing.assert_array_equal(r.wind[after], np.broadcast_to([0, 0, -1.0], r.wind[after].shape))
    pre = np.abs(r.state[before][:, STATES_BUT_X] - np.asarray(trim.state)[STATES_BUT_X]).max()
    assert pre < 1e-9
    dtheta = np.degrees(np.abs(r.state[after, 4] - trim.theta).max())
    dw = np.abs(r.state[after, 2] - trim.state[2]).max()
    # measured 0.265 deg and 0.0367 m/s: both within a factor 2 (a response ten times too weak,
    # or a doubled one, fails)
    assert 0.13 < dtheta < 0.53 and 0.018 < dw < 0.074
    altitude = -r.state[:, 11]
    assert altitude[-1] - 100.0 > 0.1
    assert -r.state_dot[-1, 11] > 0.05  # still climbing
    assert np.all(r.aux["V"] < 31.0)


def test_state_at_the_gust_time_does_not_feel_the_gust(gust_flight):
    """Causality: a step that starts at t0 cannot change the state at t0 (the exact solution
    only depends on the wind over [0, t0))."""
    r, trim = gust_flight.result, gust_flight.trim
    i0 = int(np.flatnonzero(r.t >= 5.0)[0])
    assert np.abs(r.state[i0, :9] - np.asarray(trim.state[:9])).max() < 1e-9


# --------------------------------------------------------------------------- RK4 order


class FixedControls:
    """A 'controller' holding constant controls: the RK4 integrates a smooth ODE."""

    refreshes = 0

    def __init__(self, u):
        self.u = tuple(u)

    def __call__(self, x):
        return self.u

    law = __call__


def _end_state(model, controller_factory, wind, x0, dt, duration=2.0):
    n = round(duration / dt)
    cfg = SimConfig(dt, n, math.radians(80.0), (0.0, 45.0))
    wind_half = wind.sample(np.arange(2 * n + 1) * (dt / 2), None)
    res = simulate(model, controller_factory(), wind_half, x0, n, cfg)
    assert res.t[-1] == pytest.approx(duration)
    return res.state[-1]


def _convergence_ratio(model, controller_factory, wind, x0):
    """|x_dt - x_dt/2| / |x_dt/2 - x_dt/4| at t = 2 s: 16 for a 4th-order method, 2 for 1st."""
    x1, x2, x3 = (
        _end_state(model, controller_factory, wind, x0, dt) for dt in (0.01, 0.005, 0.0025)
    )
    return np.linalg.norm(x1 - x2) / np.linalg.norm(x2 - x3)


SMOOTH_GUST = SinusoidWind(4.0, (0.5, 0.0, -0.5))  # smooth in t (no vg gate at t = 0+)


def test_rk4_is_fourth_order_on_a_smooth_gusty_flight(vehicle):
    """Fixed controls, smooth 3-D gust, open loop (unstable but inside the envelope for 2 s):
    halving dt shrinks the change of the state at t = 2 s by ~16 (measured 15.8)."""
    model, trim, _ = vehicle
    ratio = _convergence_ratio(model, lambda: FixedControls(trim.controls), SMOOTH_GUST, trim.state)
    assert ratio > 8


def test_rk4_closed_loop_gusty_flight_is_fourth_order(vehicle):
    """The truth simulator under the LQR on the same smooth gust: 4th order expected."""
    model, trim, lqr = vehicle
    ratio = _convergence_ratio(
        model, lambda: StabilityAugmentation(model, trim, lqr), SMOOTH_GUST, trim.state
    )
    assert ratio > 8


@pytest.mark.xfail(
    reason="simulate(): a wind step on a step boundary is sampled at its right limit by k4 of "
    "the preceding step (see test_state_at_the_gust_time_does_not_feel_the_gust): 1st order",
    strict=True,
)
def test_rk4_step_gust_flight_is_fourth_order(vehicle):
    """Fixed controls, case-1 updraft moved to t0 = 0.5 s (on every grid): 4th order expected
    since the right-hand side is smooth on each side of a grid point."""
    model, trim, _ = vehicle
    step = StepWind(0.5, (0.0, 0.0, -1.0))
    ratio = _convergence_ratio(model, lambda: FixedControls(trim.controls), step, trim.state)
    assert ratio > 8


def test_largest_accepted_step_keeps_still_air_flight_trimmed():
    """sim.dt_s = 0.02 (SimConfig's upper limit) in still air, 4 s."""
    cfg = config(duration=4.0, wind={}, sim={"dt_s": 0.02, "log_rate_hz": 50.0})
    r = fly(Setup.from_config(cfg), progress=False).result
    assert np.abs(r.state[:, 4] - r.state[0, 4]).max() < 1e-6


# --------------------------------------------------------------------------- envelope


def test_huge_headwind_gust_leaves_the_envelope():
    """A 60 m/s headwind step at t = 1 s: airspeed 90 m/s > 45 m/s, EnvelopeError naming the
    time and the full state."""
    cfg = config(duration=3.0, wind={"step": {"t0_s": 1.0, "delta_mps": [-60.0, 0.0, 0.0]}})
    with pytest.raises(EnvelopeError) as exc:
        fly(Setup.from_config(cfg), progress=False)
    msg = str(exc.value)
    assert "t = 1.000 s" in msg and "airspeed" in msg and "state:" in msg
    assert "theta=" in msg and "z=" in msg


def test_attitude_limit_from_config_is_enforced():
    """sim.max_attitude_deg = 10 with the 30 m/s trim at theta = -20.25 deg: out at t = 0."""
    cfg = config(duration=1.0, sim={"max_attitude_deg": 10.0})
    with pytest.raises(EnvelopeError, match=r"t = 0\.000 s: attitude beyond \+-10 deg; state:"):
        fly(Setup.from_config(cfg), progress=False)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_non_finite_state_is_an_envelope_error(vehicle):
    """A state that has blown up (u = inf) must be reported as leaving the envelope."""
    model, trim, lqr = vehicle
    x0 = list(trim.state)
    x0[0] = math.inf
    cfg = SimConfig(0.005, 1, math.radians(80.0), (0.0, 45.0))
    with pytest.raises(EnvelopeError, match="non-finite"):
        simulate(model, StabilityAugmentation(model, trim, lqr), np.zeros((21, 3)), x0, 10, cfg)


# --------------------------------------------------------------------------- reproducibility


def _arrays(log):
    return log.arrays()


def test_same_seed_is_bit_identical_and_another_seed_differs():
    """Case 3 (Dryden turbulence on all axes + sensor noise), 1 s: same seed -> identical
    logs bit for bit; another seed -> different wind, state and measurements."""
    a = fly(Setup.from_config(config("case3", duration=1.0)), progress=False).log
    b = fly(Setup.from_config(config("case3", duration=1.0)), progress=False).log
    c = fly(Setup.from_config(config("case3", duration=1.0, seed=1)), progress=False).log
    for name, arr in _arrays(a).items():
        assert arr.tobytes() == _arrays(b)[name].tobytes(), name
    assert a.meta == b.meta
    assert np.std(a.wind_true, axis=0).min() > 0.01  # there is turbulence
    for name in ("wind_true", "state_true", "state", "accel"):
        assert not np.array_equal(getattr(a, name), getattr(c, name)), name
    np.testing.assert_array_equal(a.t, c.t)


def test_log_round_trip_is_bit_for_bit(gust_flight, tmp_path):
    log = gust_flight.log
    path = log.save(tmp_path / "flight.npz")
    back = type(log).load(path)
    assert set(_arrays(back)) == set(_arrays(log))
    for name, arr in _arrays(log).items():
        got = _arrays(back)[name]
        assert got.dtype == arr.dtype and got.shape == arr.shape
        assert got.tobytes() == arr.tobytes(), name
    assert back.meta == json.loads(json.dumps(log.meta))
    assert back.meta["case"] == "case1" and back.meta["log_rate_hz"] == pytest.approx(100.0)


# --------------------------------------------------------------------------- task + Hydra


def test_simulate_task_writes_log_figure_and_summary(tmp_path):
    cfg = compose_cfg(SHORT)
    summary = run(cfg, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "flight.npz",
        "flight.png",
        "summary.json",
    ]
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk == json.loads(json.dumps(summary))
    s = on_disk
    assert s["trim"]["residual_norm"] < 1e-8
    assert s["trim"]["theta_deg"] == pytest.approx(-20.25, abs=0.05)
    assert len(s["trim"]["controls_rad"]) == 4
    assert math.degrees(s["trim"]["controls_rad"][2]) == pytest.approx(23.65, abs=0.05)
    assert s["open_loop_max_real_eig"] == pytest.approx(2.24, abs=0.02)
    assert s["closed_loop_max_real_eig"] < 0
    assert s["speed_mps"]["min"] == pytest.approx(30.0, abs=1e-6)
    assert s["speed_mps"]["max"] == pytest.approx(30.0, abs=1e-6)
    assert s["altitude_m"]["min"] == pytest.approx(100.0, abs=1e-6)
    assert s["altitude_m"]["max"] == pytest.approx(100.0, abs=1e-6)
    assert s["wind_std_mps"] == [0.0, 0.0, 0.0]
    assert s["sim_time_s"] == pytest.approx(2.0)
    assert s["wall_time_s"] > 0
    from rotorwind.flight.log import FlightLog

    log = FlightLog.load(tmp_path / "flight.npz")
    assert log.n == 201 and log.state_true is not None and log.wind_true is not None
    assert (tmp_path / "flight.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_shortening_a_case_needs_only_its_duration(tmp_path):
    cfg = compose_cfg(["case=case1", "case.duration_s=2.0", "progress=false"])
    assert run(cfg, tmp_path)["sim_time_s"] == pytest.approx(2.0)


@pytest.mark.parametrize(
    "overrides, key",
    [
        (["vehicle.mass_kg=-1"], "vehicle.mass_kg"),
        (["vehicle.mass_kg=.nan"], "vehicle.mass_kg"),
        (["vehicle.mass_kg=nan"], "vehicle.mass_kg"),
        (
            ["case=case3", "case.wind.turbulence.sigma_mps=[-0.1,0.2,0.2]"],
            "case.wind.turbulence.sigma_mps[0]",
        ),
        (["log_format=xls"], "log_format"),
    ],
)
def test_bad_config_raises_before_anything_is_written(tmp_path, overrides, key):
    out = tmp_path / "run"
    cfg = compose_cfg(SHORT + overrides)
    with pytest.raises(ConfigError) as exc:
        run(cfg, out)
    assert exc.value.key == key
    assert key in str(exc.value)
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_unknown_case_fails_in_hydra_compose():
    with pytest.raises(MissingConfigException):
        compose_cfg(["case=nope"])


# --------------------------------------------------------------------------- the script


def _script(tmp_path, *args):
    run_dir = tmp_path / "run"
    proc = run_script("simulate", *args, f"hydra.run.dir={run_dir}", cwd=tmp_path, timeout=180)
    return proc, run_dir


@pytest.mark.slow
def test_script_unknown_case_exits_non_zero(tmp_path):
    proc, run_dir = _script(tmp_path, "case=nope")
    assert proc.returncode != 0
    assert "case/nope" in proc.stderr + proc.stdout
    assert not (run_dir / "flight.npz").exists()


@pytest.mark.slow
def test_script_flies_a_short_case(tmp_path):
    proc, run_dir = _script(
        tmp_path, "case=case1", "case.duration_s=1", "case.window_s=[0,1]", "progress=false"
    )
    assert proc.returncode == 0, proc.stderr
    for name in ("flight.npz", "flight.png", "summary.json"):
        assert (run_dir / name).is_file(), name
    assert json.loads((run_dir / "summary.json").read_text())["sim_time_s"] == pytest.approx(1.0)


def test_flies_a_case_shortened_by_duration_only(tmp_path):
    """case1 with only `case.duration_s` (its window clipped), through the script's task in this
    process: the command line itself is test_script_flies_a_short_case's."""
    cfg = compose_cfg(["case=case1", "case.duration_s=1", "progress=false"])
    assert run(cfg, tmp_path / "run")["sim_time_s"] == pytest.approx(1.0)
    assert (tmp_path / "run" / "flight.npz").is_file()


# --------------------------------------------------------------------------- shortened cases

ALL_CASES = sorted(p.stem for p in (CONF_DIR / "case").glob("*.yaml"))


@pytest.mark.parametrize("name", ALL_CASES)
def test_every_case_can_be_shortened_by_its_duration_alone(name, caplog):
    """`case.duration_s=4`: windows past the end are clipped (a notice says so) for every case."""
    cfg = to_plain_cfg(compose_cfg([f"case={name}", "case.duration_s=4.0"]))
    with caplog.at_level(logging.WARNING, logger="rotorwind.flight.cases"):
        case = Setup.from_config(cfg).case
    w0, w1 = _yaml(f"case/{name}.yaml")["window_s"]
    assert case.duration == 4.0
    assert case.window == (min(w0, 2.0), 4.0)
    assert ("shortened to 4 s" in caplog.text) == (w0 > 2.0)


@pytest.mark.parametrize("name", ALL_CASES)
def test_evaluation_shortening_fits_every_case(name, caplog):
    """evaluate's duration_s: window [min(w0, T/2), T], a step moved to T/4 with its gust."""
    with caplog.at_level(logging.WARNING, logger="rotorwind.flight.cases"):
        case = fit_to_duration(_yaml(f"case/{name}.yaml"), 6.0)
    Case.from_config(case)  # flies as configured
    assert case["window_s"][1] == 6.0 and case["window_s"][0] <= 3.0
    if name == "case1":
        assert case["step_time_s"] == 1.5 and case["wind"]["step"]["t0_s"] == 1.5
        assert "step_time_s 5.0 -> 1.5" in caplog.text


def test_a_shortened_turbulent_case_flies(tmp_path):
    cfg = compose_cfg(["case=case3", "case.duration_s=1.0", "progress=false"])
    assert run(cfg, tmp_path)["sim_time_s"] == pytest.approx(1.0)
