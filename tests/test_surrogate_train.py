"""End to end on a tiny budget: the real Hydra config and Lightning Trainer, into tmp_path."""

import json
import pickle
from pathlib import Path

import pytest
import torch
from scripts_runner import run_script
from surrogate_fixtures import TINY_TRAIN, compose_train, tiny_train_cfg

from rotorwind.errors import CheckpointError, ConfigError
from rotorwind.paths import CHECKPOINT_DIR
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.surrogate.train import train


def _tb(folder):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(folder), size_guidance={"scalars": 0, "images": 0})
    ea.Reload()
    return ea


def _shipped_state():
    m = CHECKPOINT_DIR / "manifest.json"
    return m.stat().st_mtime_ns if m.exists() else None


# The tests that only read a finished tiny training share one (module scope; one xdist worker
# for the group under `--dist loadgroup`, pyproject.toml): three trainings become one.
TINY_GROUP = pytest.mark.xdist_group("tiny_training")


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """(folder, summary, shipped manifest state before) of one tiny training with TensorBoard
    figures every 6 epochs; the folder holds only its run/ and export/."""
    root = tmp_path_factory.mktemp("tiny_run")
    before = _shipped_state()
    return root, train(tiny_train_cfg(root, "figure_every_n_epochs=6")), before


@pytest.mark.slow
@TINY_GROUP
def test_tiny_training_end_to_end(tiny_run):
    tmp_path, s, before = tiny_run
    assert s["complete"] and s["exported"]
    assert _shipped_state() == before  # nothing written into the shipped checkpoints
    assert {p.name for p in tmp_path.iterdir()} == {"run", "export"}
    phases = s["training"]["phases"]
    assert [p["epochs_run"] for p in phases.values()] == [4, 4, 2, 2]
    assert phases["adam"]["optimizer_steps"] == 4 * 3  # 300 points / 100 per step
    cs = load_coefficient_set(tmp_path / "export")
    assert set(cs.max_errors) == set(s["coefficients"])
    for name in ("Cy", "Cl", "Cn", "CyT"):
        assert s["coefficients"][name]["zero_by_symmetry"]
        assert s["coefficients"][name]["max_abs_err"] == 0.0
    run = tmp_path / "run"
    assert (run / "checkpoints" / "last.ckpt").is_file()
    assert json.loads((run / "train_summary.json").read_text())["exported"] == s["exported"]

    ea = _tb(run / "tb")
    scalars = set(ea.Tags()["scalars"])
    for name in ("Cx", "Cz", "Cm", "CxT", "CzT", "ClT", "CmT", "CnT"):
        for tag in ("train/loss", "val/loss", "train/max_err_pct", "val/max_err_pct"):
            assert f"{tag}/{name}" in scalars
    assert "val/best_max_err_pct" in scalars and "hp/test_max_err_pct" in scalars
    images = set(ea.Tags()["images"])
    assert {
        "figures/shroud_slices",
        "figures/rotor_slices",
        "figures/shroud_error_map",
        "figures/rotor_error_map",
    } <= images
    assert len(ea.Images("figures/rotor_slices")) >= 2  # during training and at the end
    assert len(ea.Images("figures/rotor_slices")[-1].encoded_image_string) > 1000


@pytest.mark.slow
@TINY_GROUP
def test_resume_continues_to_the_same_result(tmp_path, tiny_run):
    """The shared run (figures on: they draw no random numbers) against a run stopped after 6
    epochs and resumed."""
    a_dir, full, _ = tiny_run
    half = train(tiny_train_cfg(tmp_path / "b", "stop_after_epochs=6"))
    assert not half["complete"] and half["exported"] is None
    resumed = train(tiny_train_cfg(tmp_path / "b", "resume=true"))
    assert resumed["training"]["resumed_from"].endswith("last.ckpt")
    assert resumed["training"]["phases"]["lm_l4"]["epochs_run"] == 2
    a = load_coefficient_set(a_dir / "export").stacked()
    b = load_coefficient_set(tmp_path / "b" / "export").stacked()
    for pa, pb in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.allclose(pa, pb, rtol=1e-10, atol=1e-12)
    for name, m in full["coefficients"].items():
        assert resumed["coefficients"][name]["max_err_pct"] == pytest.approx(
            m["max_err_pct"], rel=1e-8, abs=1e-12
        )


@pytest.mark.slow
@TINY_GROUP
def test_verify_reports_and_fails_on_an_undertrained_export(tmp_path, tiny_run):
    export = tiny_run[0] / "export"
    # the operating-point schedule's check (its rows are not asserted here; tests/test_schedule.py
    # holds it) cut to one direct trim between its nodes, as below
    one_trim = ["schedule.speeds_mps=[26.25]", "schedule.climbs_mps=[0.0]"]
    # one verification, through the script (it exits non-zero when a network misses the
    # target); its verify.json is the report verify() returns
    out = run_script(
        "verify_surrogates",
        f"checkpoints={export}",
        "grid_points=21",
        *one_trim,
        f"hydra.run.dir={tmp_path / 'verify_script'}",
    )
    assert out.returncode == 1, out.stderr[-2000:]
    assert "FAILED" in out.stdout
    report = json.loads((tmp_path / "verify_script" / "verify.json").read_text())
    assert not report["passed"] and report["derivatives_ok"]
    rows = report["coefficients"]
    assert [r["name"] for r in rows] == [
        "Cx",
        "Cy",
        "Cz",
        "Cl",
        "Cm",
        "Cn",
        "CxT",
        "CyT",
        "CzT",
        "ClT",
        "CmT",
        "CnT",
    ]
    for r in rows:
        assert {"name", "max_abs_err", "max_abs_value", "max_err_pct"} <= set(r)
    assert not (tiny_run[0] / "verify").exists()  # the shared run's folder is left as it was


@pytest.mark.slow
def test_multirun_sweep_exports_per_job(tmp_path):
    # the CSV logger: TensorBoard's figures (seconds each) are tested in the end-to-end test
    sweep = [f"hydra.sweep.dir={tmp_path / 'sweep'}", "threads=1", "logger=csv"]
    out = run_script("train", "-m", *TINY_TRAIN, "seed=0,1", *sweep)
    assert out.returncode == 0, out.stderr[-3000:]  # a sweep job missing the target only reports
    for job in ("0", "1"):
        load_coefficient_set(tmp_path / "sweep" / job / "export")


@pytest.mark.parametrize(
    "override, key",
    [
        ("optimizer.phases.adam.epochs=-1", "optimizer.phases.adam.epochs"),
        ("optimizer.phases.adam.batch_size=0", "optimizer.phases.adam.batch_size"),
        (
            "optimizer.phases.lbfgs_mse.optimizer._target_=torch.optim.Nope",
            "optimizer.phases.lbfgs_mse.optimizer._target_",
        ),
        (
            "optimizer.phases.adam.optimizer._partial_=false",
            "optimizer.phases.adam.optimizer._partial_",
        ),
        ("model.hidden=[20,0]", "model.hidden"),
        ("trainer.check_val_every_n_epoch=0", "trainer.check_val_every_n_epoch"),
        ("trainer.max_epochs=5", "trainer.max_epochs"),
        ("callbacks.checkpoint.every_n_epochs=3", "callbacks.checkpoint.every_n_epochs"),
        ("threads=0", "threads"),
        ("target_pct=0", "target_pct"),
        ("data.n_train=0", "data.n_train"),
        ("vehicle.mass_kg=-1", "vehicle.mass_kg"),
        ("resume=true", "resume"),
    ],
)
def test_bad_config_is_refused_at_start(tmp_path, override, key):
    cfg = compose_train([f"run_dir={tmp_path / 'run'}", override])
    with pytest.raises(ConfigError) as err:
        train(cfg)
    assert err.value.key == key
    assert not (tmp_path / "run").exists()  # refused before any work


class _Payload:
    def __init__(self, flag):
        self.flag = flag

    def __reduce__(self):
        return (Path.touch, (Path(self.flag),))


def test_resume_from_a_pickle_with_code_is_refused(tmp_path):
    bad = tmp_path / "last.ckpt"
    flag = tmp_path / "code_ran"
    bad.write_bytes(pickle.dumps({"state_dict": _Payload(flag), "epoch": 3}))
    cfg = compose_train([f"run_dir={tmp_path / 'run'}", f"ckpt_path={bad}"])
    with pytest.raises(CheckpointError, match="cannot be read safely"):
        train(cfg)
    assert not flag.exists()
