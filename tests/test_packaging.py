"""Configs and networks from the installed package; cases from a user's own folder."""

import json
import os
import shutil
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import pytest
import yaml
from hydra import compose, initialize_config_module
from hydra.core.hydra_config import HydraConfig
from scripts_runner import run_script

from rotorwind.errors import ConfigError
from rotorwind.evaluation.evaluate import case_config
from rotorwind.paths import (
    CHECKPOINT_DIR,
    CONF_DIR,
    CONF_SEARCH_PATH,
    ROOT,
    config_search_path,
    load_group_option,
)


def _user_case(folder: Path, name: str, speed: float) -> Path:
    """folder/case/<name>.yaml: case 3's wind, flown at `speed` m/s."""
    case = yaml.safe_load((CONF_DIR / "case" / "case3.yaml").read_text())
    (folder / "case").mkdir(parents=True, exist_ok=True)
    path = folder / "case" / f"{name}.yaml"
    path.write_text(yaml.safe_dump({**case, "name": name, "speed_mps": speed}))
    return folder


def test_shipped_files_are_package_resources():
    assert CONF_DIR == Path(str(files("rotorwind.conf")))
    assert CHECKPOINT_DIR == Path(str(files("rotorwind.checkpoints")))
    assert (CONF_DIR / "simulate.yaml").is_file() and (CONF_DIR / "case" / "case3.yaml").is_file()
    manifest = json.loads((CHECKPOINT_DIR / "manifest.json").read_text())
    assert (CHECKPOINT_DIR / manifest["weights_file"]).is_file()


def test_case_from_a_user_folder(tmp_path):
    user = _user_case(tmp_path, "mycase", 27.0)
    _user_case(tmp_path, "case3", 12.0)  # a shipped name: the app's own config comes first
    sp = [CONF_SEARCH_PATH, f"file://{user}"]
    assert load_group_option("case", "mycase", "cases", sp)["speed_mps"] == 27.0
    assert load_group_option("case", "case3", "cases", sp)["speed_mps"] == 30.0
    with pytest.raises(ConfigError, match=r"'cases'.*'mycase'.*hydra.searchpath"):
        load_group_option("case", "nocase", "cases", sp)
    with pytest.raises(ConfigError, match="unknown case 'mycase'"):  # not on the default path
        load_group_option("case", "mycase", "cases")


@pytest.fixture
def running_app(tmp_path):
    """HydraConfig as scripts/evaluate.py sees it with hydra.searchpath=[file://tmp_path]."""
    overrides = [f"hydra.searchpath=[file://{_user_case(tmp_path, 'mycase', 27.0)}]"]
    with initialize_config_module("rotorwind.conf", version_base=None):
        cfg = compose("evaluate", overrides=overrides, return_hydra_config=True)
    HydraConfig.instance().set_config(cfg)
    yield tmp_path
    HydraConfig.instance().cfg = None


def test_case_config_uses_the_running_apps_search_path(running_app):
    assert config_search_path()[1:3] == [CONF_SEARCH_PATH, f"file://{running_app}"]
    case = case_config("mycase", 5, None)
    assert case["speed_mps"] == 27.0 and case["seed"] == 5
    assert case_config("case3", None, None)["speed_mps"] == 30.0


@pytest.mark.slow
def test_user_case_through_simulate_and_evaluate(tmp_path):
    user = _user_case(tmp_path / "user", "mycase", 27.0)
    sp = f"hydra.searchpath=[file://{user}]"
    r = run_script(
        "simulate", sp, "case=mycase", "case.duration_s=2", "hydra.run.dir=sim", cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr[-2000:]
    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s["case"] == "mycase" and s["speed_mps"]["min"] == pytest.approx(27.0, abs=0.1)
    # one estimator: the case's path through evaluate is tested here, not the estimators
    r = run_script(
        "evaluate",
        sp,
        "cases=[mycase]",
        "duration_s=3",
        "estimators=[vt]",
        "hydra.run.dir=ev",
        cwd=tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    res = json.loads((tmp_path / "ev" / "results.json").read_text())
    assert list(res["cases"]) == ["mycase"]


def _tracked_tree(dest: Path) -> None:
    """The checkout's tracked and untracked (not ignored) files, copied to dest."""
    out = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        check=True,
    ).stdout
    for rel in filter(None, out.decode().split("\0")):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


@pytest.mark.slow
def test_installed_wheel_runs_from_another_folder(tmp_path):
    """A non-editable wheel, built from a copy of the tree that is then deleted, installed into
    a target folder; simulate + estimate from a third folder find configs and networks in it."""
    src, site, work = tmp_path / "src", tmp_path / "site", tmp_path / "work"
    _tracked_tree(src)
    shutil.copytree(src / "scripts", work / "scripts")
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    build = pip + ["wheel", "--no-deps", "--no-build-isolation", "-w", str(tmp_path / "whl")]
    subprocess.run([*build, str(src)], check=True, capture_output=True)
    (wheel,) = (tmp_path / "whl").glob("rotorwind-*.whl")
    subprocess.run(pip + ["install", "--no-deps", "--target", str(site), str(wheel)], check=True)
    shutil.rmtree(src)
    env = {**os.environ, "PYTHONPATH": str(site), "OPENBLAS_NUM_THREADS": "1"}

    def run(*args, jit=True):
        r = subprocess.run(
            [sys.executable, *args],
            cwd=work,
            env=env if jit else {**env, "NUMBA_DISABLE_JIT": "1"},
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr[-2000:]
        return r.stdout

    where = run(
        "-c", "import rotorwind.paths as p; print(p.__file__, p.CONF_DIR, p.CHECKPOINT_DIR)"
    )
    assert all(Path(x).is_relative_to(site) for x in where.split()), where
    # The installed copy's compiled kernels would be compiled afresh (numba's cache is per
    # source path: ~14 s for the simulator's loop, ~25 s for the default smoother's), and what
    # is tested is that the configs and networks are found: the simulator's loop runs as the
    # same functions in Python (NUMBA_DISABLE_JIT), the VT on the torch model
    run("scripts/simulate.py", "case=case3", "case.duration_s=3", "hydra.run.dir=sim", jit=False)
    est_args = ["estimator=vt", "estimator.kernel=torch", "score_from_s=1"]
    run("scripts/estimate.py", "log=sim/flight.npz", *est_args, "hydra.run.dir=est")
    est = json.loads((work / "est" / "estimate.json").read_text())
    assert est["estimator"] == "vt" and len(est["rmse_mps"]) == 3
    hydra_cfg = yaml.safe_load((work / "sim" / ".hydra" / "hydra.yaml").read_text())
    sources = hydra_cfg["hydra"]["runtime"]["config_sources"]
    assert {"path": "rotorwind.conf", "schema": "pkg", "provider": "main"} in sources
