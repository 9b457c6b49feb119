"""Two-point versions of the claim sweeps and the Monte Carlo, through the real experiment
configs, Hydra's multirun and the joblib launcher, on shortened flights: each command must
leave its jobs' results and the summary (figure, JSON, markdown table) in its sweep folder.
The two claim sweeps run their jobs in the command's own process (Hydra's basic launcher: the
experiments' joblib launcher starts a torch-importing process per job); the Monte Carlo
keeps the joblib launcher, so that path is run too."""

from __future__ import annotations

import json

import pytest
from scripts_runner import run_script

from rotorwind.errors import ConfigError
from rotorwind.evaluation.sweep_summary import SweepSummary
from rotorwind.experiments.claims import amax_table, refresh_table

# n_jobs=1: each job runs its cases in its own process (the launcher's jobs are the parallel
# level here); evaluate's default of 2 would start two more torch-importing workers per job.
SHORT = ["duration_s=2.0", "n_jobs=1"]
IN_PROCESS = ["hydra/launcher=basic"]  # the jobs one after the other in the command's process


def _multirun(tmp_path, *overrides):
    sweep = f"hydra.sweep.dir={tmp_path}"
    done = run_script("evaluate", "-m", *overrides, *SHORT, sweep, cwd=tmp_path, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return tmp_path / "summary"


@pytest.mark.slow
def test_amax_sweep_two_points(tmp_path):
    out = _multirun(tmp_path, "+experiment=amax_sweep", "vt.a_max_mps2=0.3,3.0", *IN_PROCESS)
    rows = json.loads((out / "amax.json").read_text())
    assert [r["a_max_mps2"] for r in rows] == [0.3, 3.0]
    assert (out / "amax.png").stat().st_size > 0
    assert "| 0.3 |" in (out / "amax.md").read_text()
    # a faster co-state limit follows the fluctuations more: a larger estimated sigma
    assert sum(rows[1]["case3_std_est_mps"]) > sum(rows[0]["case3_std_est_mps"])


@pytest.mark.slow
def test_refresh_sweep_two_points(tmp_path):
    out = _multirun(
        tmp_path,
        "+experiment=refresh_sweep",
        "ekf.refresh_threshold=0.02,0.5",
        "cases=[case3]",
        *IN_PROCESS,
    )
    rows = json.loads((out / "refresh.json").read_text())
    assert [r["refresh_threshold"] for r in rows] == [0.02, 0.5]
    # a larger threshold never refreshes more often
    assert rows[1]["case3"]["refreshes"] <= rows[0]["case3"]["refreshes"]
    assert "| 2 |" in (out / "refresh.md").read_text()


@pytest.mark.slow
def test_monte_carlo_two_seeds(tmp_path):
    # two estimators (the experiment's four add minutes, not plumbing): the aggregate over
    # seeds is still per case and per estimator
    out = _multirun(
        tmp_path, "+experiment=monte_carlo", "seed=0,1", "cases=[case3]", "estimators=[vt,ekf]"
    )
    agg = json.loads((out / "aggregate.json").read_text())
    assert agg["runs"] == 2 and sorted(agg["seeds"]) == [0, 1]
    assert agg["cases"]["case3"]["vt"]["mean_err_mps"]["ug"]["n"] == 2
    assert agg["cases"]["case3"]["ekf"]["mean_err_mps"]["ug"]["n"] == 2
    assert (out / "aggregate.png").exists()


def test_summary_tables_from_rows():
    amax = [
        {
            "a_max_mps2": 1.0,
            "case1_settle_s": 1.5,
            "case1_overshoot_mps": 0.06,
            "case3_max_abs_mean_err_mps": 0.01,
            "case3_std_est_mps": [0.1, 0.2, 0.3],
            "case3_std_true_mps": [0.2, 0.2, 0.2],
        }
    ]
    assert "| 1 | 1.50 | 0.060 | 0.010 | 0.100, 0.200, 0.300 |" in amax_table(amax)
    case = {
        "refreshes": 7,
        "wall_time_s": 1.25,
        "rmse_mps": [0.1, 0.2, 0.3],
        "final_mean_err_mps": [0.01, -0.02, 0.0],
        "converged": True,
    }
    text = refresh_table([{"refresh_threshold": 0.05, "case3": case}])
    assert "| 5 | 7 | 1.25 | 0.100, 0.200, 0.300 | 0.010, -0.020, 0.000 | yes |" in text
    with pytest.raises(ConfigError, match="sweep_summary.kind"):
        SweepSummary(kind="nope")
