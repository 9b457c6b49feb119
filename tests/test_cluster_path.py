"""Issue 13.3: the cluster path. `hydra/launcher=slurm` runs the submitit launcher; its local
twin `submitit_local` goes through the same code (job pickling, submission, result files),
so a user's first SLURM sweep is not the first run of it."""

from __future__ import annotations

import json

import pytest
from scripts_runner import run_script


@pytest.mark.slow
def test_submitit_local_sweep_two_seeds(tmp_path):
    done = run_script(
        "evaluate",
        "-m",
        "hydra/launcher=submitit_local",
        "cases=[case2]",
        "seed=0,1",
        "duration_s=3",
        "estimators=[vt,ekf]",
        f"hydra.sweep.dir={tmp_path}",
        cwd=tmp_path,
        timeout=900,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    results = {s: json.loads((tmp_path / f"seed={s}" / "results.json").read_text()) for s in (0, 1)}
    assert (tmp_path / ".submitit").is_dir()  # the jobs went through submitit
    for seed, res in results.items():
        assert res["seed"] == seed
        case = res["cases"]["case2"]
        assert case["truth"]["mean_mps"][2] == pytest.approx(-1.0, abs=0.3)  # <w_g> = -1 m/s
        for est in ("vt", "ekf"):
            assert all(0 < r < 5 for r in case[est]["rmse_mps"])
    # two seeds, two noise draws: the estimates differ (identical runs would be a launcher bug)
    a, b = (results[s]["cases"]["case2"]["vt"]["rmse_mps"] for s in (0, 1))
    assert a != b
