"""A second vehicle (conf/vehicle/small_fan.yaml) through the whole pipeline, and its checkpoints
refused by the shipped vehicle (and the shipped ones by it)."""

import json
import math

import pytest
import yaml
from hydra import compose, initialize_config_dir
from scripts_runner import run_script
from surrogate_fixtures import TINY_TRAIN

from rotorwind.errors import CheckpointError, ConfigError
from rotorwind.paths import CHECKPOINT_DIR, CONF_DIR
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.tasks import estimate as estimate_task
from rotorwind.tasks.trim_table import trim_rows
from rotorwind.vehicle.params import VehicleParams, default_vehicle

S = 0.8  # the small fan's length scale (conf/vehicle/small_fan.yaml)


def _vehicle(name: str) -> dict:
    return yaml.safe_load((CONF_DIR / "vehicle" / f"{name}.yaml").read_text())


def _small() -> VehicleParams:
    return VehicleParams.from_config(_vehicle("small_fan"))


def test_small_fan_follows_its_stated_scaling_rule():
    big, small = _vehicle("shrouded_fan"), _vehicle("small_fan")
    scale = {"mass_kg": 0.5, "shroud_diameter_m": S, "air_density_kgm3": 1.0}
    for key, f in scale.items():
        assert small[key] == pytest.approx(f * big[key], rel=1e-12), key
    assert small["inertia_kgm2"] == pytest.approx([0.5 * S**2 * i for i in big["inertia_kgm2"]])
    lengths = ("radius_m", "chord_m", "root_cutout_m", "hub_z_upper_m", "hub_z_lower_m")
    for key in lengths:
        assert small["rotor"][key] == pytest.approx(S * big["rotor"][key], rel=1e-12), key
    # tip speed kept: 314.159265 rad/s x 0.55 m = 172.79 m/s (config rounded to 1e-6 rad/s)
    tip = small["rotor"]["omega_radps"] * small["rotor"]["radius_m"]
    assert tip == pytest.approx(big["rotor"]["omega_radps"] * big["rotor"]["radius_m"], rel=1e-8)
    for key in ("f_x_m2", "f_z_m2"):
        assert small["shroud"][key] == pytest.approx(S**2 * big["shroud"][key], rel=1e-12)
    assert small["shroud"]["h_m_m"] == pytest.approx(S * big["shroud"]["h_m_m"], rel=1e-12)
    changed = {*lengths, "omega_radps", "f_x_m2", "f_z_m2", "h_m_m"}
    for group in ("rotor", "shroud"):  # everything else (non-dimensional) is unchanged
        for key, value in big[group].items():
            if key not in changed:
                assert small[group][key] == value, (group, key)
    assert _small().digest() != default_vehicle().digest()


def test_small_fan_trims_at_its_cruise_speed():
    """25 m/s (conf/vehicle_pipeline.yaml): the shroud's k of the shipped vehicle at 30 m/s."""
    cfg = yaml.safe_load((CONF_DIR / "vehicle_pipeline.yaml").read_text())
    speed = cfg["speed_mps"]
    controller = yaml.safe_load((CONF_DIR / "controller" / "lqr.yaml").read_text())
    rows = trim_rows(
        {
            "vehicle": _vehicle("small_fan"),
            "controller": controller,
            "speeds_mps": [speed, 30.0],
            "altitude_m": 100.0,
        }
    )
    small, big30 = (
        rows[0],
        trim_rows(
            {
                "vehicle": _vehicle("shrouded_fan"),
                "controller": controller,
                "speeds_mps": [30.0],
                "altitude_m": 100.0,
            }
        )[0],
    )
    assert small["residual"] < 1e-10
    # advance ratio of level flight: V / (Omega R) = 25 / 172.79
    P = _small()
    assert small["gamma"] == pytest.approx(speed / (P.rotor.omega * P.rotor.radius), rel=1e-9)
    # measured: k 1.4767 (small, 25 m/s) vs 1.4672 (shipped, 30 m/s); theta -17.65 deg
    assert small["k"] == pytest.approx(big30["k"], abs=0.02)
    assert small["theta_deg"] == pytest.approx(-17.65, abs=0.05)
    assert small["closed_loop_max_real_eig"] < 0.0 < small["open_loop_max_real_eig"]
    # at 30 m/s the small fan flies much more nose-down than the shipped one (-25.2 vs -20.3)
    assert rows[1]["theta_deg"] < big30["theta_deg"] - 4.0
    assert 0.0 < small["k"] < 2.0 and small["gamma"] < 0.3  # inside the networks' boxes


def test_pipeline_refuses_the_shipped_checkpoint_folder():
    from rotorwind.tasks.vehicle_pipeline import _out_dirs

    with pytest.raises(ConfigError, match="out_dir"):
        _out_dirs(CHECKPOINT_DIR.parent, ["vt"])


def _quoted(overrides) -> str:
    return "[" + ",".join(f'"{o}"' for o in overrides) + "]"


@pytest.mark.slow
def test_small_fan_pipeline_end_to_end(tmp_path):
    """Tiny budget (surrogate_fixtures.TINY_TRAIN; the networks' and the schedule's targets
    relaxed: the plumbing is tested, not the 1 %), a 6 s flight in a case of a user folder,
    the VT (the EKF runs the same way)."""
    user = tmp_path / "user"
    (user / "case").mkdir(parents=True)
    case = yaml.safe_load((CONF_DIR / "case" / "case3.yaml").read_text())
    (user / "case" / "cruise.yaml").write_text(yaml.safe_dump({**case, "name": "cruise"}))
    shipped = (CHECKPOINT_DIR / "manifest.json").stat().st_mtime_ns
    out = tmp_path / "out"
    r = run_script(
        "vehicle_pipeline",
        "vehicle=small_fan",
        f"out_dir={out}",
        "case=cruise",
        "case.duration_s=6",
        f"hydra.searchpath=[file://{user}]",
        "target_pct=100",
        "train_overrides=" + _quoted([*TINY_TRAIN, "logger=csv", "threads=1"]),
        # the check's sizes cut too (its errors are not asserted): a 21-point grid, and the
        # schedule against one direct trim between its nodes instead of 30
        "verify_overrides="
        + _quoted(
            [
                "threads=1",
                "grid_points=21",
                "schedule.target_pct=100",
                "schedule.speeds_mps=[26.25]",
                "schedule.climbs_mps=[0.0]",
            ]
        ),
        "estimators=[vt]",
        'estimate_overrides=["score_from_s=2"]',
        cwd=tmp_path,
        timeout=900,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    s = json.loads((out / "pipeline.json").read_text())
    assert (CHECKPOINT_DIR / "manifest.json").stat().st_mtime_ns == shipped
    assert s["vehicle_digest"] == _small().digest()
    assert s["trim"]["theta_deg"] == pytest.approx(-17.65, abs=0.05)
    assert s["verification"]["derivatives_ok"]
    ref = json.loads((out / "checkpoints" / "manifest.json").read_text())
    assert ref["vehicle_digest"] == _small().digest()
    # the flight: trimmed in the case's mean wind, speed held within 1 m/s of 25 m/s
    assert s["flight"]["trim"]["residual_norm"] < 1e-10 and 0 < s["flight"]["trim"]["k"] < 2
    assert 24.0 < s["flight"]["speed_mps"]["min"] <= s["flight"]["speed_mps"]["max"] < 26.0
    assert list(s["estimates"]) == ["vt"]
    assert all(math.isfinite(x) for x in s["estimates"]["vt"]["rmse_mps"])

    # each vehicle refuses the other's networks: in the loader every estimator uses ...
    with pytest.raises(CheckpointError, match="vehicle parameter mismatch"):
        load_coefficient_set(out / "checkpoints", default_vehicle())
    with pytest.raises(CheckpointError, match="vehicle parameter mismatch"):
        load_coefficient_set(None, _small())
    # ... and through the estimate task: the shipped vehicle's model, the pipeline's own flight
    # log (in this process: that scripts/estimate.py turns a project error into exit code 2 is
    # tests/test_file_errors.py's CLI test; the pipeline above ran the script itself)
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
        cfg = compose(
            "estimate",
            overrides=[
                "vehicle=shrouded_fan",
                "estimator=vt",
                f"log={out / 'flight' / 'flight.npz'}",
                f"checkpoints={out / 'checkpoints'}",
                "score_from_s=2",
            ],
        )
    with pytest.raises(CheckpointError, match="vehicle parameter mismatch"):
        estimate_task.run(cfg, tmp_path / "refused")
    assert not (tmp_path / "refused" / "estimate.npz").exists()
