"""Scheduled EKF: the gain table's interpolation, its nodes against the refreshed filter's
steady gain, convergence on a steady wind, solver agreement, out-of-table policy, config
errors, and the comparison command end to end on shortened cases."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir

from rotorwind.config import to_plain
from rotorwind.errors import ConfigError, RotorwindError
from rotorwind.estimation import ekf_model
from rotorwind.estimation.ekf import EKFConfig, KalmanBucyFilter
from rotorwind.estimation.ekf_scheduled import (
    GainTable,
    ScheduleConfig,
    ScheduledKalmanFilter,
    schedule_variables,
)
from rotorwind.estimation.factory import build_estimator, coefficient_set, estimate
from rotorwind.estimation.nn_model import network_model
from rotorwind.evaluation.evaluate import case_config
from rotorwind.flight.run import Setup, fly
from rotorwind.flight.sensors import SensorNoise
from rotorwind.paths import CONF_DIR
from rotorwind.vehicle.dynamics import attitude_trig, rotation_body_to_ned, wind_in_body
from rotorwind.vehicle.params import VehicleParams


def _compose(name, overrides=()):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return to_plain(compose(name, overrides=list(overrides)))


@pytest.fixture(scope="module", autouse=True)
def _one_torch_thread():
    """As the scripts run (tasks.common.setup_torch): tiny ops, where threads only contend."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def cfg():
    return _compose("scheduled_ekf")


@pytest.fixture(scope="module")
def vehicle(cfg):
    params = VehicleParams.from_config(cfg["vehicle"])
    return params, coefficient_set("networks", params)


def _schedule(V=(28.0, 32.0), h=(90.0, 110.0), policy="clamp"):
    return {
        "airspeed_range_mps": list(V),
        "airspeed_nodes": 2,
        "altitude_range_m": list(h),
        "altitude_nodes": 2,
        "out_of_table": policy,
    }


def _noise_free_tuning():
    """The EKF process noise the evaluation uses on noise-free logs (tuned without noise)."""
    nf = next(v for v in _compose("evaluate")["variants"] if v["name"] == "noise_free")
    return {k: v for k, v in nf["estimator_overrides"]["ekf"].items() if k != "initial_state"}


def _filter(cfg, vehicle, tuning=None, **schedule):
    params, coefs = vehicle
    est = dict(cfg["scheduled"], **(tuning or {}), schedule=_schedule(**schedule))
    sensors = SensorNoise.from_config(cfg["sensors"])
    return build_estimator(est, params, sensors, coefs)


@pytest.fixture(scope="module")
def steady_log(cfg):
    """Noise-free 6 s flight in a steady 3-D wind (case 3's mean, no turbulence)."""
    case = case_config("case3", 0, 6.0)
    case["wind"] = {"mean_mps": [1.0, 1.0, -1.0]}
    case["window_s"] = [0.0, 6.0]
    noise_free = next(v for v in cfg["variants"] if v["name"] == "noise_free")["sensors"]
    setup = Setup.from_config({**cfg, "sensors": {**cfg["sensors"], **noise_free}, "case": case})
    return fly(setup, progress=False).log


# -- the table ------------------------------------------------------------------------------
def _linear_table():
    V, h = np.array([20.0, 25.0, 40.0]), np.array([50.0, 100.0, 150.0, 160.0])
    VV, hh = np.meshgrid(V, h, indexing="ij")
    scalar = 1.0 + 2.0 * VV - 0.5 * hh
    mat = np.stack([VV, hh, VV - hh, 3.0 + 0 * VV], -1).reshape(3, 4, 2, 2)
    return GainTable(V, h, {"s": scalar, "m": mat}), V, h


def test_bilinear_reproduces_a_linear_table_exactly():
    table, _, _ = _linear_table()
    rng = np.random.default_rng(1)
    Vq, hq = rng.uniform(20, 40, (7, 5)), rng.uniform(50, 160, (7, 5))
    cells, outside = table.locate(Vq, hq)
    assert not outside.any()
    np.testing.assert_allclose(table.interpolate("s", cells), 1 + 2 * Vq - 0.5 * hq, rtol=1e-14)
    m = table.interpolate("m", cells)
    assert m.shape == (7, 5, 2, 2)
    np.testing.assert_allclose(m[..., 0, 1], hq, rtol=1e-14)
    np.testing.assert_allclose(m[..., 1, 0], Vq - hq, rtol=1e-13)


def test_bilinear_hits_the_nodes_exactly():
    table, V, h = _linear_table()
    VV, hh = np.meshgrid(V, h, indexing="ij")
    cells, outside = table.locate(VV, hh)
    assert not outside.any()
    assert (table.interpolate("s", cells) == table.values["s"]).all()
    assert (table.interpolate("m", cells) == table.values["m"]).all()


def test_outside_the_table_clamps_to_the_edge_and_is_flagged():
    table, _, _ = _linear_table()
    cells, outside = table.locate(np.array([10.0, 50.0, 30.0]), np.array([100.0, 100.0, 200.0]))
    np.testing.assert_allclose(
        table.interpolate("s", cells), [1 + 40 - 50, 1 + 80 - 50, 1 + 60 - 80], rtol=1e-14
    )
    assert outside.tolist() == [[True, True, False], [False, False, True]]


def test_schedule_variables_match_the_vehicle_model():
    rng = np.random.default_rng(2)
    s = rng.normal(size=(4, 15))
    s[:, 0] += 30.0
    s[:, 11] = -rng.uniform(50, 150, 4)
    V, h = schedule_variables(s)
    for k in range(4):
        R = rotation_body_to_ned(attitude_trig(*(float(a) for a in s[k, 3:6])))
        wb = wind_in_body(R, *(float(a) for a in s[k, 12:]))
        assert V[k] == pytest.approx(math.dist(s[k, :3], wb), rel=1e-13)
    np.testing.assert_array_equal(h, -s[:, 11])


# -- config ---------------------------------------------------------------------------------
def test_config_composes_the_refreshed_filters_values(cfg):
    ekf, sch = cfg["ekf"], cfg["scheduled"]
    assert sch["name"] == "ekf_scheduled" and "schedule" in sch
    assert {k: v for k, v in sch.items() if k not in ("name", "schedule")} == {
        k: v for k, v in ekf.items() if k != "name"
    }
    # a tuning change of conf/estimator/ekf.yaml reaches the scheduled filter
    tuned = _compose("scheduled_ekf", ["estimator@scheduled=ekf_scheduled"])["scheduled"]
    assert tuned["wind_process_sigma"] == _compose("evaluate")["ekf"]["wind_process_sigma"]


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"schedule": None}, "estimator.schedule"),
        ({"airspeed_nodes": 1}, "estimator.schedule.airspeed_nodes"),
        ({"altitude_nodes": 2.5}, "estimator.schedule.altitude_nodes"),
        ({"airspeed_range_mps": [40.0, 20.0]}, "estimator.schedule.airspeed_range_mps"),
        ({"altitude_range_m": [100.0]}, "estimator.schedule.altitude_range_m"),
        ({"out_of_table": "extrapolate"}, "estimator.schedule.out_of_table"),
    ],
)
def test_config_errors_name_the_key(change, key):
    sched = _schedule()
    cfg = {"schedule": sched}
    if "schedule" in change:
        cfg = {}
    else:
        sched.update(change)
    with pytest.raises(ConfigError) as err:
        ScheduleConfig.from_config(cfg)
    assert err.value.key == key


# -- the filter -----------------------------------------------------------------------------
def test_table_nodes_are_the_refreshed_filters_steady_gain(cfg, vehicle):
    params, coefs = vehicle
    sch = _filter(cfg, vehicle)
    assert isinstance(sch, ScheduledKalmanFilter)
    dt = 0.01
    table = sch.table(dt)
    lin = sch.linearisations()
    ref = KalmanBucyFilter(
        network_model(params, coefs),
        EKFConfig.from_config(
            cfg["scheduled"], SensorNoise.from_config(cfg["sensors"]).state_sigma
        ),
    )
    ref.set_sample_time(dt)
    for i, j in np.ndindex(2, 2):
        x = torch.tensor(lin["state"][i, j])
        u = torch.tensor(lin["controls"][i, j])
        A, H = ref._jacobians(x, u, torch.zeros(3, dtype=torch.float64))
        K, _ = ref.gain(A, H, float(ekf_model.airspeed(x, torch.zeros(3))))
        np.testing.assert_allclose(table.values["K"][i, j], K, rtol=1e-10, atol=1e-12)
        # the trim node in zero wind looks up its own gain
        s = np.concatenate([lin["state"][i, j], np.zeros(3)])
        cells, outside = table.locate(*schedule_variables(s))
        assert not outside.any()
        np.testing.assert_allclose(table.interpolate("K", cells), K, rtol=1e-8, atol=1e-10)
    # constant air density: the gain does not change with altitude
    np.testing.assert_allclose(table.values["K"][:, 0], table.values["K"][:, 1], rtol=1e-9)


def test_steady_wind_converges_and_solvers_agree(cfg, vehicle, steady_log):
    sch = _filter(cfg, vehicle, _noise_free_tuning())  # a noise-free log
    (est,) = estimate(sch, steady_log)
    err = est.wind - steady_log.wind_true
    # measured 0.0117 m/s with the noise-free tuned process noise (wind 8.56 m/s/sqrt(s): a
    # wider band than the former 2.0, which gave 0.0024); ~2.5x that
    assert np.abs(err[-100:].mean(0)).max() < 0.03
    assert np.abs(err[0]).max() > 0.9  # it did start from zero wind
    d = est.diagnostics
    assert d["table_lookups"] == len(steady_log.t) and d["table_clamped"] == 0
    assert d["riccati_solves"] == 0 and d["solver"] == "parallel"
    assert est.extra["wind_var"].shape == (len(steady_log.t), 3)
    # the sequential reference gives the same recursion (first 0.8 s)
    short = type(steady_log)(
        **{
            k: (v[:81] if isinstance(v, np.ndarray) and v.shape[:1] == steady_log.t.shape else v)
            for k, v in vars(steady_log).items()
        }
    )
    seq = _filter(cfg, vehicle, _noise_free_tuning())
    seq.cfg = type(seq.cfg)(**{**vars(seq.cfg), "solver": "sequential"})
    (ref,) = estimate(seq, short)
    np.testing.assert_allclose(ref.wind, est.wind[:81], atol=1e-9)


def test_out_of_table_error_or_clamp(cfg, vehicle, steady_log):
    # the flight is at ~29-31 m/s airspeed: a table from 33 m/s up does not hold it
    strict = _filter(cfg, vehicle, V=(33.0, 36.0), policy="error")
    with pytest.raises(RotorwindError, match=r"left the gain table at t = 0\.00 s.*airspeed"):
        estimate(strict, steady_log)
    loose = _filter(cfg, vehicle, V=(33.0, 36.0), policy="clamp")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        (est,) = estimate(loose, steady_log)
    assert any("outside the table" in str(w.message) for w in caught)
    d = est.diagnostics
    assert d["table_clamped"] == d["table_lookups"] == d["table_clamped_airspeed"]
    assert np.isfinite(est.wind).all()


@pytest.mark.slow
def test_comparison_command_two_cases(tmp_path):
    from rotorwind.experiments.scheduled import compare

    cfg = _compose("scheduled_ekf", ["cases=[case1,case3]", "duration_s=2.0"])
    out = compare(cfg, tmp_path)
    saved = json.loads((tmp_path / "scheduled_ekf.json").read_text())
    assert (tmp_path / "scheduled_ekf.png").exists()
    assert (tmp_path / "scheduled_ekf_paper.png").exists()
    assert set(saved["variants"]) == {"paper", "noise_free"}
    for var in saved["variants"].values():
        assert set(var["cases"]) == {"case1", "case3"}
        for c in var["cases"].values():
            for label in ("ekf", "ekf_scheduled"):
                e = c[label]
                for key in ("rmse_mps", "max_abs_err_mps", "mean_err_mps", "final_mean_err_mps"):
                    assert len(e[key]) == 3 and np.isfinite(e[key]).all()
                assert e["wall_time_s"] > 0 and isinstance(e["tends_to_truth"], bool)
            assert c["ekf_scheduled"]["gain_work"]["table_lookups"] == 201
            assert c["ekf"]["gain_work"]["kind"] == "refresh"
    # the numbers, not only their shapes (measured on 2 s flights, 2026-12-16):
    summary = out["summary"]
    # noise-free the two filters agree to 0.012 m/s (the K table is the refreshed gain)
    assert summary["noise_free"]["max_difference_mps"] < 0.035
    for vname, var in saved["variants"].items():
        for c in var["cases"].values():
            ref, sch = (np.array(c[k]["rmse_mps"]) for k in ("ekf", "ekf_scheduled"))
            # measured within 4 %; atol for a component with no wind (case-1 v_g: 7e-4 m/s)
            np.testing.assert_allclose(sch, ref, rtol=0.1, atol=0.002)
            if vname == "paper":  # the sensor noise is felt: v_g rmse 0.025 m/s with the
                # process noise tuned on the tuning set (noise-free case 1: 2.8e-5)
                assert ref[1] > 0.005 and sch[1] > 0.005
    # noise-free case 1 has no lateral wind: v_g stays at 7.6e-4 m/s rms (2.8e-5 with the former
    # process noise; this is the realistic variant's tuning on a noise-free log)
    c1 = saved["variants"]["noise_free"]["cases"]["case1"]
    assert max(c1["ekf"]["rmse_mps"][1], c1["ekf_scheduled"]["rmse_mps"][1]) < 3e-3
    report = (tmp_path / "scheduled_ekf.md").read_text()
    assert "| case3 | ekf_scheduled |" in report and "Sensors: noise_free" in report
    assert out["summary"]["paper"]["wall_time_s"]["ekf"] > 0
