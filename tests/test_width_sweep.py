"""Hidden-width sweep (issue 7): the experiment config, the summary on hand-made job results
with known answers, and a two-width sweep end to end (real configs, joblib launcher, Lightning)."""

import json

import pytest
import yaml
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from scripts_runner import run_script
from surrogate_fixtures import TINY_TRAIN, compose_train

from rotorwind.errors import ConfigError, RotorwindError
from rotorwind.experiments.width_sweep import (
    combined_verdict,
    run,
    smallest,
    smallest_from_here_on,
    verdict,
)
from rotorwind.paths import CHECKPOINT_DIR, CONF_DIR
from rotorwind.surrogate.data import NAMES

ZERO = ("Cy", "Cl", "Cn", "CyT")


def compose_summary(overrides=()):
    with initialize_config_dir(str(CONF_DIR), version_base=None):
        return compose("width_sweep", overrides=list(overrides))


def compose_experiment(*overrides):
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return compose(
            "train", overrides=["+experiment=width_sweep", *overrides], return_hydra_config=True
        )


# ---- the experiment -------------------------------------------------------------------------
def test_experiment_sweeps_the_width_with_joblib_at_one_reduced_budget():
    cfg = compose_experiment()
    assert cfg.hydra.launcher._target_.endswith("JoblibLauncher")
    assert cfg.hydra.launcher.n_jobs == 2 and cfg.threads == 1
    widths = cfg.hydra.sweeper.params["model.hidden"]
    assert "[18,18]" in widths and "[20,20]" in widths
    # the budget is reduced, identical for every width (only model.hidden is swept)
    paper = compose_train()
    assert cfg.data.n_train < paper.data.n_train
    assert cfg.optimizer.phases.lm_l4.epochs < paper.optimizer.phases.lm_l4.epochs
    assert cfg.data.n_test == paper.data.n_test and cfg.data.grid_points == paper.data.grid_points
    # each job exports into its own directory, never into the shipped checkpoints/
    export = OmegaConf.to_container(cfg, resolve=False)["export_dir"]
    assert export == "${hydra:runtime.output_dir}/export"


def test_full_budget_is_exactly_the_shipped_training():
    full = compose_experiment("width_budget=full")
    paper = compose_train()
    assert OmegaConf.to_container(full.data) == OmegaConf.to_container(paper.data)
    assert OmegaConf.to_container(full.optimizer) == OmegaConf.to_container(paper.optimizer)


# ---- the summary on hand-made results -------------------------------------------------------
def _job(root, num, width, errs=None, seed=0, n_train=10000, complete=True, default=0.1):
    d = root / str(num)
    (d / ".hydra").mkdir(parents=True)
    (d / ".hydra" / "config.yaml").write_text(
        yaml.safe_dump({"seed": seed, "model": {"hidden": [width, width]}})
    )
    errs = errs or {}
    coeffs = {
        n: {
            "max_err_pct": 0.0 if n in ZERO else errs.get(n, default),
            "zero_by_symmetry": n in ZERO,
            "passed": n in ZERO or errs.get(n, default) < 1.0,
        }
        for n in NAMES
    }
    phases = {
        "adam": {"epochs": 4, "batch_size": 100, "loss_power": 2.0, "epochs_run": 4},
        "lm_l4": {"epochs": 2, "batch_size": None, "loss_power": 4.0, "epochs_run": 2},
    }
    training = {
        "seed": seed,
        "data_seed": 0,
        "n_train": n_train,
        "n_val": 100,
        "n_test": 100,
        "grid_points": 11,
        "phases": phases,
        "fit_time_s": float(width),
    }
    summary = {"complete": complete, "coefficients": coeffs, "training": training}
    (d / "train_summary.json").write_text(json.dumps(summary))
    return d


@pytest.fixture
def sweeps(tmp_path):
    """Sweep a: the claim holds (smallest width for all = 20, every width from 32 on);
    sweep b (another budget): width 12 already meets 1 %."""
    a = tmp_path / "a"
    _job(a, 0, 8, {"Cx": 0.2, "Cz": 3.0, "CxT": 5.0}, seed=0)
    _job(a, 1, 8, {"Cx": 0.9, "Cz": 2.0, "CxT": 4.0}, seed=1)  # 2nd seed: worst of the two
    _job(a, 2, 12, {"Cz": 0.5, "CxT": 2.0})
    _job(a, 3, 18, {"CxT": 1.0})  # exactly 1 % misses "< 1 %"
    _job(a, 4, 20, {"CxT": 0.8})
    _job(a, 5, 24, {"CnT": 1.2})
    _job(a, 6, 32, {})
    _job(a, 7, 16, {}, complete=False)  # stopped early: left out
    (a / "8" / ".hydra").mkdir(parents=True)  # started, never finished: left out, listed
    (a / "8" / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"model": {"hidden": [9, 9]}}))
    (a / "summary" / ".hydra").mkdir(parents=True)  # another Hydra run, not a train job
    (a / "summary" / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"sweep_dir": str(a)}))
    b = tmp_path / "b"
    _job(b, 0, 8, {"CzT": 1.5}, n_train=40000)
    _job(b, 1, 12, {}, n_train=40000)
    _job(b, 2, 20, {}, n_train=40000)
    _job(b / "narrow", 0, 4, {"Cz": 7.0}, n_train=40000)  # a sweep inside: more widths
    return a, b


def test_summary_known_answers(sweeps, tmp_path):
    a, b = sweeps
    cfg = compose_summary([f"sweep_dir={a}", f"compare_dirs=[{b}]"])
    res = run(cfg)
    assert res["verdict"] == "depends on the budget"
    sa, sb = res["sweeps"]
    assert sa["widths"] == [8, 12, 18, 20, 24, 32]
    assert sa["incomplete_jobs"] == [str(a / "7"), str(a / "8")]
    assert sa["seeds"]["8"] == [0, 1]
    assert sa["max_err_pct"]["Cx"][0] == 0.9 and sa["max_err_pct"]["CxT"][0] == 5.0
    assert sa["zero_by_symmetry"] == list(ZERO)
    assert sa["smallest_width_all"] == 20
    assert sa["smallest_width_all_from_here_on"] == 32
    per = sa["smallest_width_per_coefficient"]
    assert per["Cx"] == 8 and per["Cz"] == 12 and per["CxT"] == 20 and per["CnT"] == 8
    assert all(per[n] == 8 for n in ZERO)
    assert sa["worst_coefficient"][:2] == ["CxT", "CxT"] and sa["worst_max_err_pct"][0] == 5.0
    assert sa["all_meet_target"] == [False, False, False, True, False, True]
    assert sa["claim"]["verdict"] == "confirmed"
    assert sa["budget"]["n_train"] == 10000 and "n_train 10000" in sa["budget_label"]
    assert sb["widths"] == [4, 8, 12, 20]
    assert sb["smallest_width_all"] == 12 and sb["claim"]["verdict"] == "refuted"
    assert sb["smallest_width_per_coefficient"]["CzT"] == 4  # 4 meets it, 8 does not
    assert sb["smallest_width_per_coefficient_from_here_on"]["CzT"] == 12
    assert sb["smallest_width_per_coefficient"]["Cz"] == 8
    # written into the sweep directory
    on_disk = json.loads((a / "width_sweep.json").read_text())
    assert on_disk["sweeps"][0]["smallest_width_all"] == 20
    md = (a / "width_sweep.md").read_text()
    assert "| CxT | **5.000** | **2.000** | **1.000** | 0.800 | 0.100 | 0.100 | 20 / 20 |" in md
    assert "| CnT | 0.100 | 0.100 | 0.100 | 0.100 | **1.200** | 0.100 | 8 / 32 |" in md
    assert sa["smallest_width_per_coefficient_from_here_on"]["CnT"] == 32
    assert "confirmed" in md and "refuted" in md
    png = (a / "width_sweep.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_verdict_rules():
    assert smallest([8, 12, 20], [False, True, True]) == 12
    assert smallest([8, 12], [False, False]) is None
    assert smallest_from_here_on([8, 12, 20], [True, False, True]) == 20
    assert smallest_from_here_on([8, 12, 20], [True, True, False]) is None
    assert verdict([8, 20], None, 18)["verdict"] == "inconclusive"
    assert verdict([20, 24], 20, 18)["verdict"] == "inconclusive"  # nothing <= 18 tried
    assert verdict([16, 18, 20], 20, 18)["verdict"] == "confirmed"
    assert verdict([16, 18, 20], 18, 18)["verdict"] == "refuted"
    refuted = {"claim": {"verdict": "refuted"}, "budget": {"n_train": 1}}
    confirmed = {"claim": {"verdict": "confirmed"}, "budget": {"n_train": 1}}
    assert combined_verdict([refuted, refuted]) == "refuted"
    assert combined_verdict([refuted, confirmed]) == "depends on the seed"  # same budget


def test_summary_errors(tmp_path, sweeps):
    a, _ = sweeps
    with pytest.raises(ConfigError, match="sweep_dir"):
        run(compose_summary([f"sweep_dir={tmp_path / 'missing'}"]))
    with pytest.raises(ConfigError, match=r"compare_dirs\[0\]"):
        run(compose_summary([f"sweep_dir={a}", f"compare_dirs=[{tmp_path / 'missing'}]"]))
    (tmp_path / "empty").mkdir()
    with pytest.raises(RotorwindError, match="no job"):
        run(compose_summary([f"sweep_dir={tmp_path / 'empty'}"]))
    mixed = tmp_path / "mixed"
    _job(mixed, 0, 8)
    _job(mixed, 1, 12, n_train=40000)
    with pytest.raises(RotorwindError, match="different data or training budgets"):
        run(compose_summary([f"sweep_dir={mixed}"]))
    uneven = tmp_path / "uneven"
    d = _job(uneven, 0, 8)
    (d / ".hydra" / "config.yaml").write_text(yaml.safe_dump({"model": {"hidden": [8, 4]}}))
    with pytest.raises(RotorwindError, match="different widths"):
        run(compose_summary([f"sweep_dir={uneven}"]))
    other = tmp_path / "other"
    d = _job(other, 0, 8)
    summary = json.loads((d / "train_summary.json").read_text())
    summary["training"]["n_test"] = 200
    (d / "train_summary.json").write_text(json.dumps(summary))
    with pytest.raises(RotorwindError, match="other held-out points"):
        run(compose_summary([f"sweep_dir={a}", f"compare_dirs=[{other}]"]))
    with pytest.raises(ConfigError, match="claim_min_width"):
        run(compose_summary([f"sweep_dir={a}", "claim_min_width=0"]))


# ---- end to end: two widths through the real experiment --------------------------------------
@pytest.mark.slow
def test_two_width_sweep_end_to_end(tmp_path):
    manifest = CHECKPOINT_DIR / "manifest.json"
    before = manifest.stat().st_mtime_ns if manifest.exists() else None
    sweep = tmp_path / "sweep"
    out = run_script(
        "train",
        "-m",
        "+experiment=width_sweep",
        *TINY_TRAIN,
        "model.hidden=[4,4],[8,8]",
        "logger=csv",
        # the two jobs in this command's process (the experiment's joblib launcher would start
        # a torch-importing process per job; the composed-config test above holds its settings,
        # and tests/test_sweeps.py's Monte Carlo runs that launcher)
        "hydra/launcher=basic",
        f"hydra.sweep.dir={sweep}",
    )
    assert out.returncode == 0, out.stderr[-3000:]
    assert (manifest.stat().st_mtime_ns if manifest.exists() else None) == before
    for job in ("0", "1"):
        assert (sweep / job / "export" / "manifest.json").is_file()  # exported per job
    # the experiment's Hydra callback summarised the sweep when its last job ended
    auto = json.loads((sweep / "summary" / "width_sweep.json").read_text())
    assert auto["sweeps"][0]["widths"] == [4, 8]
    out = run_script("width_sweep", f"sweep_dir={sweep}", f"hydra.run.dir={tmp_path / 'summary'}")
    assert out.returncode == 0, out.stderr[-3000:]
    assert "| Cx |" in out.stdout
    res = json.loads((sweep / "width_sweep.json").read_text())
    (s,) = res["sweeps"]
    assert s["widths"] == [4, 8] and s["budget"]["n_train"] == 300
    assert set(s["max_err_pct"]) == set(NAMES)
    assert all(len(v) == 2 for v in s["max_err_pct"].values())
    assert s["zero_by_symmetry"] == list(ZERO)
    assert (sweep / "width_sweep.png").is_file() and (sweep / "width_sweep.md").is_file()
