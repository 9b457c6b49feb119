"""The tuning set and the tuning studies (issue 13.1): the set is disjoint from the reported
cases, the objective is what it says, and a 2-trial study runs through the real configs."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from scripts_runner import run_script

from rotorwind.config import to_plain
from rotorwind.errors import ConfigError
from rotorwind.paths import CONF_DIR
from rotorwind.tuning.flights import check_disjoint, reported_cases, tuning_flight, tuning_set
from rotorwind.tuning.objective import flight_score, max_mask
from rotorwind.tuning.trial import estimator_config, run_trial

OBJ = {"max_weight": 0.25, "step_allowance_s": 2.0}


def _tune_cfg(*overrides: str) -> dict:
    """conf/tune.yaml composed as scripts/tune.py composes it (plain, resolved)."""
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return to_plain(compose("tune", overrides=list(overrides)))


def test_tuning_set_is_every_flight_and_disjoint_from_the_cases():
    names = _tune_cfg()["flights"]
    assert sorted(names) == tuning_set() and len(names) == 8
    cases = reported_cases()
    assert {f"case{i}" for i in range(1, 6)} <= set(cases)  # and the manoeuvre cases
    flights = [tuning_flight(n) for n in names]
    check_disjoint(flights, cases)  # raises on a shared name or (wind, seed, speed)
    for f in flights:
        assert f["name"] not in cases
        for c in cases.values():
            same = (c.get("wind"), c.get("seed"), c.get("speed_mps"))
            assert (f["wind"], f["seed"], f["speed_mps"]) != same
            assert f["seed"] >= 100  # no noise realisation of a case or of the Monte Carlo seeds
    assert {f["speed_mps"] for f in flights} == {25.0, 30.0, 35.0}


def test_disjointness_check_refuses_a_case_and_its_twin():
    cases = reported_cases()
    with pytest.raises(ConfigError, match="is a reported case"):
        check_disjoint([cases["case3"]], cases)
    twin = {**cases["case1"], "name": "tune_case1_copy"}  # same wind, seed and speed
    with pytest.raises(ConfigError, match="same flight as case1"):
        check_disjoint([twin], cases)
    reseeded = {**twin, "seed": 101}
    check_disjoint([reseeded], cases)


def test_objective_closed_form_and_step_allowance():
    t = np.arange(0.0, 10.0, 0.01)
    truth = np.zeros((t.size, 3))
    est = np.tile([0.3, -0.4, 0.0], (t.size, 1))  # |e| = 0.5 everywhere
    est[(t >= 5.0) & (t < 6.0), 2] = 2.0  # inside the stepped component's allowance
    flight = {"window_s": [0.0, 10.0], "wind": {"step": {"t0_s": 5.0, "delta_mps": [0, 0, 1]}}}
    s = flight_score(t, est, truth, flight, OBJ)
    rms = np.sqrt((0.25 * 900 + (0.25 + 4.0) * 100) / 1000)  # 900 samples at 0.5, 100 at 2.06
    assert s["rms_mps"] == pytest.approx(rms, rel=1e-12)
    assert s["max_mps"] == pytest.approx(0.4, rel=1e-12)  # the 2.0 is left out, the 0.4 is not
    assert s["score"] == pytest.approx(rms + 0.25 * 0.4, rel=1e-12)
    keep = max_mask(t, flight, 2.0)
    assert keep[:, :2].all() and (~keep[:, 2]).sum() == 200  # 2 s at 100 Hz, w only
    flight["window_s"] = [6.0, 10.0]  # outside the allowance nothing is dropped
    s = flight_score(t, est, truth, flight, OBJ)
    assert s["rms_mps"] == pytest.approx(0.5, rel=1e-12) and s["max_mps"] == pytest.approx(0.4)


def test_process_groups_set_the_ekf_entries_and_are_refused_for_the_vt():
    cfg = {**_tune_cfg("estimator=ekf"), "rate_process_sigma": 0.7}
    ekf = dict(cfg["estimator"])
    cfg["velocity_process_sigma"] = 0.02
    sigma = estimator_config(cfg)["state_process_sigma"]
    assert sigma[0:3] == [0.02] * 3 and sigma[6:9] == [0.7] * 3
    assert sigma[3:6] == ekf["state_process_sigma"][3:6]
    assert sigma[9:] == ekf["state_process_sigma"][9:]
    assert estimator_config(cfg)["initial_state"] == "measurement"  # the realistic variant
    vt = {"name": "vt", "use_true_state": True}
    assert (
        estimator_config(
            {**cfg, "estimator": vt, "rate_process_sigma": None, "velocity_process_sigma": None}
        )["use_true_state"]
        is False
    )
    with pytest.raises(ConfigError, match="rate_process_sigma"):
        estimator_config({**cfg, "estimator": vt, "velocity_process_sigma": None})
    with pytest.raises(ConfigError, match="variant"):
        estimator_config({**cfg, "variant": "paper_exact"})


@pytest.mark.slow
@pytest.mark.parametrize("estimator", ["vt", "ekf"])
def test_two_trial_study_on_a_tiny_flight(tmp_path, estimator):
    record = tmp_path / "record.json"
    args = [
        "-m",
        f"+tuning={estimator}",
        "flights=[tune_vstep_down]",
        "duration_s=4.0",
        "hydra.sweeper.n_trials=2",
        "hydra.sweeper.sampler.n_startup_trials=2",
        f"record={record}",
        f"cache_dir={tmp_path / 'cache'}",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
    ]
    done = run_script("tune", *args, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    rec = json.loads(record.read_text())
    assert rec == json.loads((tmp_path / "sweep" / "study.json").read_text())
    assert rec["n_trials"] == 2 and rec["sampler"]["seed"] == 13
    assert rec["flights"] == ["tune_vstep_down"] and rec["estimator"] == estimator
    values = [t["objective_mps"] for t in rec["trials"]]
    assert rec["best"]["objective_mps"] == min(values)
    assert set(rec["best"]["params"]) == set(rec["search_space"])
    # the recorded best trial is reproduced by a direct trial with its constants, from the cache
    trial = json.loads((tmp_path / "sweep" / str(rec["best"]["job"]) / "trial.json").read_text())
    overrides = ["flights=[tune_vstep_down]", "duration_s=4.0", f"cache_dir={tmp_path / 'cache'}"]
    cfg = _tune_cfg(*overrides)
    cfg["estimator"] = trial["estimator"]  # the trial's constants, process groups applied
    again = run_trial(cfg)
    assert again["objective_mps"] == pytest.approx(rec["best"]["objective_mps"], rel=1e-12)
