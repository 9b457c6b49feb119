"""Evaluation: metrics on hand-made series, the report built from results.json, and the
evaluation, aggregation and dropout tasks end to end on shortened flights."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from rotorwind.evaluation.aggregate import aggregate, interval
from rotorwind.evaluation.evaluate import evaluate
from rotorwind.evaluation.metrics import error_stats, step_response, window_mask
from rotorwind.evaluation.report import miss_reason, write_report
from rotorwind.paths import CONF_DIR


def test_error_stats_known_answers():
    truth = np.array([[1.0, 0.0, -2.0], [1.0, 0.0, 2.0], [1.0, 0.0, -2.0], [1.0, 0.0, 2.0]])
    est = truth + np.array([[0.1, 0.0, 0.0], [-0.1, 0.0, 0.0], [0.1, 0.3, 0.0], [-0.1, -0.3, 0.4]])
    s = error_stats(est, truth)
    assert s["rmse_mps"] == pytest.approx([0.1, np.sqrt(0.09 / 2), 0.2])
    assert s["max_abs_err_mps"] == pytest.approx([0.1, 0.3, 0.4])
    assert s["mean_err_mps"] == pytest.approx([0.0, 0.0, 0.1])
    assert s["max_err_pct_of_peak"][0] == pytest.approx(10.0)
    assert s["max_err_pct_of_peak"][1] is None  # zero truth: no peak to relate to
    assert s["max_err_pct_of_peak"][2] == pytest.approx(20.0)
    assert s["peak_abs_true_mps"] == pytest.approx([1.0, 0.0, 2.0])


def test_step_response_overshoot_and_settling():
    t = np.arange(0, 10, 0.01)
    est = np.where(t < 2, 0.0, -1.0 - 0.2 * np.exp(-((t - 3) ** 2)) * (t > 2))
    est = np.where((t >= 2) & (t < 3), -(t - 2) * 1.2, est)
    r = step_response(t, est, 2.0, -1.0, 0.05)
    assert r["w_overshoot_mps"] == pytest.approx(0.2, abs=1e-3)
    # |est + 1| <= 0.05 once 0.2 exp(-(t-3)^2) <= 0.05, i.e. t - 3 >= sqrt(ln 4)
    assert r["w_settle_time_s"] == pytest.approx(1.0 + np.sqrt(np.log(4.0)), abs=0.02)
    never = step_response(t, np.zeros_like(t), 2.0, -1.0, 0.05)
    assert never["w_settle_time_s"] is None and never["w_overshoot_mps"] == 0.0


def test_settling_needs_the_response_to_stay_in_the_band():
    """Issue 13.3: an undamped oscillation that happens to end the record inside the band has
    not settled, nor has a response that enters the band less than the hold time before the
    end; a damped one settles at its last entry into the band."""
    from rotorwind.evaluation.metrics import SETTLE_HOLD_S

    t = np.arange(0, 20.0001, 0.01)
    # the literal VT form's pattern: -1 - cos(2 pi (t - 5) / T), T chosen so that the record
    # ends at a crossing of the final value -1 (inside the 5 cm/s band)
    period = 15.0 / 7.25
    osc = np.where(t < 5, 0.0, -1.0 - np.cos(2 * np.pi * (t - 5) / period))
    assert abs(osc[-1] + 1.0) < 0.05  # ends inside the band ...
    assert step_response(t, osc, 5.0, -1.0, 0.05)["w_settle_time_s"] is None  # ... not settled
    # a ramp reaching the band (0.95) at t - 5 = 14.5 s, 0.5 s before the end: too late to tell
    late = np.where(t < 5, 0.0, -np.clip((t - 5) * 0.95 / 14.5, 0.0, 1.0))
    assert step_response(t, late, 5.0, -1.0, 0.05)["w_settle_time_s"] is None
    # a ramp reaching it 1.5 s before the end (past the hold): settled at the entry,
    # |-(t - 5) / 13 + 1| <= 0.05 from t - 5 = 0.95 * 13 = 12.35 s
    ramp = np.where(t < 5, 0.0, -np.clip((t - 5) / 13.0, 0.0, 1.0))
    assert SETTLE_HOLD_S <= 15.0 - 12.35
    assert step_response(t, ramp, 5.0, -1.0, 0.05)["w_settle_time_s"] == pytest.approx(
        12.35, abs=0.011
    )
    # a damped oscillation -1 - exp(-t/tau) cos(w t): settled after its last swing past 5 cm/s
    tau, omega = 1.0, 2 * np.pi
    damped = np.where(t < 5, 0.0, -1.0 - np.exp(-(t - 5) / tau) * np.cos(omega * (t - 5)))
    settle = step_response(t, damped, 5.0, -1.0, 0.05)["w_settle_time_s"]
    # the swing at 2.5 s (0.082 m/s) is still outside; the envelope is inside from ln 20 s
    assert 2.5 < settle <= tau * np.log(1 / 0.05) + 0.01


def test_final_window_mean_error():
    from rotorwind.evaluation.metrics import final_window

    t = np.arange(0.0, 10.01, 0.01)
    truth = np.zeros((t.size, 3))
    est = np.where(t[:, None] >= 6.0, [0.1, -0.2, 0.0], [5.0, 5.0, 5.0])
    out = final_window(t, est, truth, 4.0, tol=0.15)
    assert out["final_window_s"] == pytest.approx([6.0, 10.0])
    assert out["final_mean_err_mps"] == pytest.approx([0.1, -0.2, 0.0])
    assert out["final_abs_err_max_mps"] == pytest.approx(0.2) and not out["tends_to_truth"]
    assert "tends_to_truth" not in final_window(t, est, truth, 4.0)


def test_window_mask_rejects_empty_window():
    t = np.linspace(0, 1, 11)
    assert window_mask(t, (0.2, 0.5)).sum() == 4
    with pytest.raises(ValueError, match="holds no sample"):
        window_mask(t, (2.0, 3.0))


def test_interval_matches_student_t():
    iv = interval([1.0, 2.0, 3.0, 4.0], 0.95)
    assert iv["mean"] == pytest.approx(2.5)
    assert iv["half_width"] == pytest.approx(3.182446305 * np.std([1, 2, 3, 4], ddof=1) / 2)


def _cfg(overrides):
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        return compose("evaluate", overrides=overrides)


@pytest.mark.slow
def test_evaluate_end_to_end_shortened(tmp_path):
    cfg = _cfg(["cases=[case1,case3]", "duration_s=3.0", "estimators=[vt,ekf]"])
    res = evaluate(cfg, tmp_path)
    saved = json.loads((tmp_path / "results.json").read_text())
    for name in ("case1", "case3"):
        assert (tmp_path / f"{name}.png").exists()
        c = saved["cases"][name]
        for est in ("vt", "ekf"):
            for key in ("mean_mps", "std_mps", "rmse_mps", "max_abs_err_mps"):
                assert len(c[est][key]) == 3 and np.isfinite(c[est][key]).all()
            assert c[est]["wall_time_s"] > 0
        assert len(c["truth"]["mean_mps"]) == 3 and c["window_s"][1] == 3.0
    assert "w_overshoot_mps" in saved["cases"]["case1"]["vt"]
    assert len(saved["cases"]["case3"]["ekf"]["final_mean_err_mps"]) == 3
    _check_against_a_direct_run(cfg, saved, "case3")
    report = (tmp_path / "report.md").read_text()
    assert "Timing" in report and "case3" in report
    # the report is built from results.json: change a number there and the report follows
    res["cases"]["case3"]["vt"]["mean_err_mps"][0] = 123.456
    write_report(res, cfg.paper, tmp_path / "report2.md")
    assert "123.4560" in (tmp_path / "report2.md").read_text()


def _check_against_a_direct_run(cfg, saved, name):
    """The numbers, not the shapes: fly the case and run the primary variant's VT and EKF
    directly (flight, factory, metrics); results.json must hold the same truth statistics
    and errors (deterministic: to 1e-9 m/s)."""
    from omegaconf import OmegaConf

    from rotorwind.estimation.factory import build_estimator, coefficient_set, estimate
    from rotorwind.evaluation.evaluate import case_config, estimator_config
    from rotorwind.flight.run import Setup, fly
    from rotorwind.flight.sensors import SensorNoise
    from rotorwind.vehicle.params import VehicleParams

    plain = OmegaConf.to_container(cfg, resolve=True)
    variant = plain["variants"][0]
    case = case_config(name, plain.get("seed"), plain.get("duration_s"))
    sensors = {**plain["sensors"], **(variant.get("sensors") or {})}
    log = fly(Setup.from_config({**plain, "sensors": sensors, "case": case}), progress=False).log
    mask = window_mask(log.t, case["window_s"])
    saved_case = saved["cases"][name]
    truth_mean = log.wind_true[mask].mean(0)
    np.testing.assert_allclose(saved_case["truth"]["mean_mps"], truth_mean, atol=1e-12)
    params = VehicleParams.from_config(plain["vehicle"])
    coefs = coefficient_set(plain.get("coefficients", "networks"), params, plain.get("checkpoints"))
    for est_name in ("vt", "ekf"):
        ec = estimator_config(plain, est_name, case, variant)
        design = SensorNoise.from_config(plain["sensors"])
        (est,) = estimate(build_estimator(ec, params, design, coefs), log)
        stats = error_stats(est.wind[mask], log.wind_true[mask])
        for key in ("rmse_mps", "mean_err_mps", "max_abs_err_mps"):
            np.testing.assert_allclose(saved_case[est_name][key], stats[key], atol=1e-9)


def test_miss_reason_from_the_bound_and_the_noise_free_twin():
    """A max-error bar below the window-mean Cramer-Rao bound is infeasible; above it, the
    averaging time the noise needs is dt (per-sample sigma / bar)^2; a % bar is converted
    with the peak the % came from."""
    c = {
        "window_s": [0.0, 10.0],
        "bound": {
            "accel_sigma_mps2": 0.05,
            "mean_wind_std_mps": [0.01, 0.01, 0.01],
            "per_sample_std_mps": [0.2, 0.2, 0.2],
            "samples": 1001,
        },
        "vt": {"peak_abs_true_mps": [2.0, 2.0, 2.0]},
    }
    infeasible = {"name": "x", "bar": 0.005, "estimator": "vt", "metric": "max_abs_err_mps"}
    assert "below the Cramer-Rao bound" in miss_reason({**infeasible, "component": 1}, c, None)
    pct = {"name": "y", "bar": 5.0, "estimator": "vt", "metric": "max_err_pct_of_peak"}
    # peak 2 m/s, bar 5 % of it = 0.1 m/s, need = 0.01 s * (0.2 / 0.1)^2 = 0.04 s
    text = miss_reason({**pct, "component": 0}, c, {"y": {"value": 1.0, "pass": True}})
    assert "(0.1000 m/s)" in text and ">= 0.040 s" in text
    assert "Without sensor noise: 1.0000, met." in text
    ekf = {**pct, "estimator": "ekf", "component": 0}  # no accelerometer: no bound sentence
    assert miss_reason(ekf, c, None) == ""


def test_unknown_case_fails_before_running(tmp_path):
    from rotorwind.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown case 'case9'"):
        evaluate(_cfg(["cases=[case9]", "coefficients=analytic"]), tmp_path)
    with pytest.raises(ConfigError, match="final_window_s"):
        evaluate(_cfg(["cases=[case3]", "coefficients=analytic", "final_window_s=-1"]), tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_aggregate_of_hand_made_results():
    def result(err):
        entry = {
            "mean_err_mps": [err, 0.0, -err],
            "rmse_mps": [1, 1, 1],
            "max_abs_err_mps": [2, 2, 2],
            "std_mps": [0.1, 0.1, 0.1],
            "wall_time_s": 1.0,
        }
        return {"seed": 0, "cases": {"case3": {"vt": entry, "ekf": entry}}}

    agg = aggregate([result(0.01), result(0.03)], 0.95)
    iv = agg["cases"]["case3"]["vt"]["mean_err_mps"]["ug"]
    assert iv["mean"] == pytest.approx(0.02) and iv["n"] == 2
    assert iv["half_width"] == pytest.approx(12.7062047 * np.std([0.01, 0.03], ddof=1) / np.sqrt(2))


def test_noisy_copies_redraw_only_the_sensor_noise():
    """The batched-VT benchmark's flights: same truth, independent noise per copy."""
    import yaml
    from flight_fixtures import short_flight

    from rotorwind.evaluation.bench import noisy_copies
    from rotorwind.flight.sensors import SensorNoise
    from rotorwind.paths import CONF_DIR

    log = short_flight(0.5, {"mean_mps": [1.0, 0.0, 0.0]}, noise=True, seed=0)
    sensors = SensorNoise.from_config(yaml.safe_load((CONF_DIR / "sensors/paper.yaml").read_text()))
    copies = noisy_copies(log, sensors, 40)
    a, b = copies[:2]
    assert a.state_true is log.state_true and np.array_equal(a.wind_true, log.wind_true)
    assert not np.array_equal(a.state, b.state) and not np.array_equal(a.accel, b.accel)
    # each state's and axis's noise sigma over 40 x 51 samples is the sensor's: sampling error
    # 1/sqrt(2 * 2040) = 1.6 %; measured ratios 0.974-1.010 (states), 0.992-1.004 (accel)
    state = np.stack([c.state - c.state_true for c in copies]).reshape(-1, 12)
    accel = np.stack([c.accel - c.accel_true for c in copies]).reshape(-1, 3)
    np.testing.assert_allclose(state.std(0) / np.asarray(sensors.state_sigma), 1.0, atol=0.06)
    np.testing.assert_allclose(accel.std(0) / sensors.accel_sigma, 1.0, atol=0.06)
    # and independent: correlation of two copies' normalised noise (612 values, standard
    # error 1/sqrt(612) = 0.04) measured 0.075; identical copies would give 1
    sigma = np.asarray(sensors.state_sigma)
    na, nb = ((c.state - c.state_true) / sigma for c in (a, b))
    assert abs(np.corrcoef(na.ravel(), nb.ravel())[0, 1]) < 0.2


def _task_inputs(overrides=()):
    from rotorwind.config import to_plain
    from rotorwind.evaluation.evaluate import case_config

    cfg = to_plain(_cfg(list(overrides)))
    cases = {n: case_config(n, None, None) for n in cfg["cases"]}
    return cfg, cfg["variants"], cases


def test_units_of_work_split_variants_and_put_the_longest_first():
    """The shipped config: 5 cases x 3 variants share no estimate, so 15 units; the 20 s case
    1 with the paper variant's two estimators is the least work and comes last."""
    from rotorwind.evaluation.evaluate import _tasks

    cfg, variants, cases = _task_inputs()
    tasks = _tasks(cfg, variants, cases)
    assert len(tasks) == 15 and all(len(m) == 1 for _, m in tasks)
    assert sorted((n, m[0]["name"]) for n, m in tasks) == sorted(
        (n, v["name"]) for n in cases for v in variants
    )
    assert tasks[-1][0] == "case1" and tasks[-1][1][0]["name"] == "paper"
    work = [float(cases[n]["duration_s"]) * len(m[0].get("estimators") or cfg["estimators"])
            for n, m in tasks]  # fmt: skip
    assert work == sorted(work, reverse=True)


def test_variants_that_share_an_estimate_stay_in_one_unit():
    """A variant that differs from the first only in an override of an estimator it does not
    run asks for the same estimates: one unit, in the config's order; the others apart."""
    from rotorwind.evaluation.evaluate import _tasks

    cfg, variants, cases = _task_inputs(["cases=[case3]"])
    overrides = {**variants[0]["estimator_overrides"], "ekf_scheduled": {"tol": 1.0}}
    twin = {**variants[0], "name": "twin", "estimator_overrides": overrides}
    tasks = _tasks(cfg, [variants[0], variants[1], twin, variants[2]], cases)
    names = sorted([v["name"] for v in m] for _, m in tasks)
    assert names == [["noise_free"], ["paper"], ["realistic", "twin"]]


def test_coefficient_set_loaded_once_per_process():
    """The units of one worker share the run's coefficient set (and the schedule memoised on
    it); another vehicle gets its own."""
    from dataclasses import replace

    from rotorwind.config import to_plain
    from rotorwind.evaluation.evaluate import _coefficients
    from rotorwind.vehicle.params import VehicleParams

    cfg = to_plain(_cfg([]))
    params = VehicleParams.from_config(cfg["vehicle"])
    assert _coefficients(cfg, params) is _coefficients(cfg, params)
    other = replace(params, mass=params.mass * 1.01)
    cfg_analytic = {**cfg, "coefficients": "analytic"}
    assert _coefficients(cfg_analytic, other) is not _coefficients(cfg_analytic, params)
