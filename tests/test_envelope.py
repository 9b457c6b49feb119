"""The envelope evaluation (issue 11 item 4): its flights, its goals, a reduced run end to end."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from scripts_runner import run_script

from rotorwind.experiments.envelope import checks, flights, gust_recovery, wind_name
from rotorwind.paths import CONF_DIR

REPORTED = {"case1", "case2", "case3", "case4", "case5"}


def _cfg(*overrides):
    from rotorwind.config import to_plain

    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return to_plain(compose("envelope", overrides=list(overrides)))


def test_flights_cover_the_issue_and_are_not_the_reported_cases():
    plan = flights(_cfg())
    kinds = [k for k, _, _ in plan.values()]
    assert kinds.count("level") == 7 and kinds.count("gust") == 8
    assert kinds.count("steady_wind") == 6 and kinds.count("manoeuvre") == 5
    speeds = sorted(c["speed_mps"] for k, c, _ in plan.values() if k == "level")
    assert speeds == [10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0]
    assert not REPORTED & set(plan)
    seeds = [c["seed"] for _, c, _ in plan.values()]
    assert len(set(seeds)) == len(seeds) and 0 not in seeds  # case 1-5 fly seed 0
    for name, (kind, case, ref) in plan.items():
        assert case["window_s"][1] == case["duration_s"], name  # windows resolved to the end
        if kind == "manoeuvre":
            assert ref in plan and plan[ref][0] == "level" and "plan" in case


def test_wind_names():
    assert wind_name([-5.0, 0.0, 0.0]) == "headwind_5"
    assert wind_name([2.5, 0.0, 0.0]) == "tailwind_2.5"
    assert wind_name([0.0, 5.0, 0.0]) == "crosswind_5"


def test_gust_recovery_is_the_peak_ratio_on_the_gust_axis():
    class Log:
        wind_true = np.zeros((5, 3))

    Log.wind_true[:, 2] = [0.0, -1.0, -3.0, -1.0, 0.0]
    est = Log.wind_true * 0.9
    case = {"wind": {"one_minus_cosine": {"amplitude_mps": [0.0, 0.0, -3.0]}}}
    out = gust_recovery(Log, est, case)
    assert out["gust_axis"] == "wg" and out["peak_ratio"] == pytest.approx(0.9, abs=1e-12)


def _result(kind, mean, rmse, **extra):
    entry = {"mean_err_mps": mean, "rmse_mps": rmse, **extra}
    return {"kind": kind, "variants": {"realistic": {"vt": entry}}, **extra}


def test_checks_against_hand_made_numbers():
    cfg = _cfg("estimators=[vt]", "fit_check_estimators=[]")
    cfg["variants"] = cfg["variants"][:1]
    results = {
        "level_25": _result("level", [0.01, -0.05, 0.0], [0.1, 0.1, 0.1]),
        "turn": _result("manoeuvre", [0.0, 0.0, 0.0], [0.14, 0.16, 0.1]),
    }
    results["turn"]["reference"] = "level_25"
    got = {(c["flight"], c["metric"]): c for c in checks(results, cfg)}
    level = got[("level_25", "max |mean err| [m/s]")]
    assert level["value"] == pytest.approx(0.05) and level["bar"] == 0.04 and not level["pass"]
    turn = got[("turn", "rmse / level_25 rmse (worst axis)")]
    assert turn["value"] == pytest.approx(1.6) and not turn["pass"]


@pytest.mark.slow
def test_envelope_reduced_run(tmp_path):
    """One level flight and one gust, two estimators, both variants, through the script."""
    done = run_script(
        "envelope",
        f"hydra.run.dir={tmp_path}",
        "estimators=[vt,smoother]",
        "level.speeds_mps=[20.0]",
        "level.duration_s=14",
        "~manoeuvres",
        "steady_winds.winds_mps=[]",
        "gusts.lengths_m=[60.0]",
        "~gusts.amplitudes_mps.longitudinal",
        "gusts.duration_s=10",
        "n_jobs=1",
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads((tmp_path / "envelope.json").read_text())
    assert set(out["flights"]) == {"level_20", "gust_vertical_60m"}
    level = out["flights"]["level_20"]["variants"]
    # the operating-point schedule: no bias off 30 m/s (issue 11: was -0.42 m/s on u_g at 20)
    assert np.abs(level["noise_free"]["vt"]["mean_err_mps"]).max() < 0.02
    assert 18.0 < level["noise_free"]["airspeed_mps"] < 20.0  # 20 m/s ground, 1 m/s tailwind
    gust = out["flights"]["gust_vertical_60m"]["variants"]["noise_free"]
    assert abs(gust["smoother"]["peak_ratio"] - 1.0) < 0.1  # issue 12's gust goal
    assert gust["vt"]["peak_ratio"] < 0.8  # the VT's a_MAX = 1 m/s^2 cuts a 3 m/s, 2 s gust
    assert (tmp_path / "envelope.png").stat().st_size > 0
    assert "## Goals:" in (tmp_path / "envelope.md").read_text()
