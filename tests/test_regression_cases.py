"""Regression values of the five cases (issue 13.4): every variant, VT and EKF, the
errors the README reports, on 20 s flights (the stored file's overrides), against
tests/data/five_cases.json at a tolerance that float reordering cannot reach and a change of
the physics or of a default cannot stay under.

Regenerate after an intended change (and say why in the commit):
    python scripts/evaluate.py duration_s=20 'estimators=[vt,ekf]' hydra.run.dir=runs/regression
    python scripts/regression_values.py results=runs/regression/results.json
"""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from rotorwind.evaluation.regression import FORMAT, mismatches, regression_values
from rotorwind.paths import CONF_DIR

DATA = Path(__file__).parent / "data" / "five_cases.json"


@pytest.fixture(scope="module")
def stored():
    ref = json.loads(DATA.read_text())
    assert ref["format"] == FORMAT
    return ref


def test_stored_file_covers_the_five_cases_both_estimators_every_variant(stored):
    values = stored["values"]
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("evaluate")
    assert set(values) == {v["name"] for v in cfg.variants}
    for variant in values.values():
        assert set(variant) == {f"case{i}" for i in range(1, 6)}
        for case in variant.values():
            assert {"vt", "ekf"} <= set(case)
    assert "w_settle_time_s" in values[next(iter(values))]["case1"]["vt"]


def test_tolerance_trips_on_a_small_change(stored):
    """A 1e-3 relative change of one stored value (far below what a default change does)
    is caught; the stored values compare equal to themselves."""
    values, tol = stored["values"], stored["tolerance"]
    assert mismatches(values, values, tol["rel"], tol["abs"]) == []
    moved = copy.deepcopy(values)
    entry = moved[next(iter(moved))]["case3"]["vt"]
    entry["rmse_mps"][1] *= 1.001
    bad = mismatches(values, moved, tol["rel"], tol["abs"])
    assert len(bad) == 1 and "case3/vt/rmse_mps" in bad[0]
    del moved[next(iter(moved))]["case4"]["ekf"]
    assert any("missing" in line for line in mismatches(values, moved, tol["rel"], tol["abs"]))


@pytest.mark.slow
@pytest.mark.parametrize("case", [f"case{i}" for i in range(1, 6)])
def test_five_cases_reproduce_the_stored_values(stored, case, tmp_path):
    """One case a test (every variant), so that pytest-xdist spreads the replay over workers;
    a case's flights and estimates do not depend on the other cases of the run."""
    from rotorwind.evaluation.evaluate import evaluate

    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose("evaluate", overrides=[*stored["overrides"], f"cases=[{case}]", "n_jobs=1"])
    got = regression_values(evaluate(cfg, tmp_path), stored["metrics"])
    want = {v: {case: cases[case]} for v, cases in stored["values"].items()}
    tol = stored["tolerance"]
    bad = mismatches(want, got, tol["rel"], tol["abs"])
    assert not bad, f"{len(bad)} values moved (regenerate if intended):\n" + "\n".join(bad[:40])
