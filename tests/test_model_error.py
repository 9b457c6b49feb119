"""Model-error budget (issue 12 item 6): the table arithmetic, a short run of the real config."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hydra import compose, initialize_config_dir

from rotorwind.config import to_plain
from rotorwind.errors import ConfigError
from rotorwind.experiments import model_error as me
from rotorwind.paths import CONF_DIR


def budget_cfg(overrides=()):
    with initialize_config_dir(str(CONF_DIR), version_base="1.3"):
        return to_plain(compose("model_error", overrides=list(overrides)))


def test_perturbed_vehicle_scales_one_parameter():
    cfg = budget_cfg()
    veh = cfg["vehicle"]
    out = me.perturbed_vehicle(veh, "inertia", 5.0)
    assert out["inertia_kgm2"] == pytest.approx([1.05 * v for v in veh["inertia_kgm2"]])
    assert out["mass_kg"] == veh["mass_kg"] and veh["inertia_kgm2"] != out["inertia_kgm2"]
    out = me.perturbed_vehicle(veh, "drag_fz", -5.0)
    assert out["shroud"]["f_z_m2"] == pytest.approx(0.95 * veh["shroud"]["f_z_m2"])
    assert out["shroud"]["f_x_m2"] == veh["shroud"]["f_x_m2"]


def test_slope_tolerance_and_linearity_closed_form():
    # b(e) = b0 + s e + c e^2: central slope s, nonlinearity 2 c e^2 / (2 s e) = c e / s
    b0, s, c, e = np.array([0.01, 0.0, -0.02]), np.array([0.2, -0.01, 0.25]), 0.004, 5.0
    entry = me.slope_entry(b0, b0 + s * e + c * e**2, b0 - s * e + c * e**2, e, 0.05)
    assert entry["slope"] == pytest.approx(s.tolist())
    assert entry["nonlinearity"] == pytest.approx(2 * c * e**2 / (2 * 0.25 * e))
    assert entry["tolerance"] == pytest.approx(0.05 / 0.25)


def test_unknown_parameter_names_the_key():
    cfg = budget_cfg(["parameters=[mass,weight]"])
    with pytest.raises(ConfigError, match="'parameters'.*weight"):
        me.BudgetSpec.from_config(cfg)


@pytest.mark.slow
def test_mass_entry_short_flight(tmp_path):
    """Mass and f_x on a 12 s flight through conf/model_error.yaml (VT, noise-free)."""
    cfg = budget_cfg(
        [
            "parameters=[mass,drag_fx]",
            "estimators=[vt]",
            "accel_axes=[z]",
            "linearity=false",
            "case.duration_s=12.0",
            "window_s=[6.0,null]",
        ]
    )
    result = me.run_budget(cfg, tmp_path, progress=False)
    mass = result["estimators"]["vt"]["sources"]["mass"]
    # issue 12: +5 % mass on case 3 gave +1.0 m/s u_g and +1.1 m/s w_g (0.20 / 0.22 per %);
    # measured here 0.197 / -0.006 / 0.223 m/s per %
    assert 0.1 < mass["slope"][0] < 0.4 and 0.1 < mass["slope"][2] < 0.45
    assert abs(mass["slope"][1]) < 0.05
    assert mass["tolerance"] == pytest.approx(0.05 / max(np.abs(mass["slope"])))
    # a z-accelerometer bias moves w_g by about bias / (dg_z/dw_g): measured 0.023 m/s
    # per 0.01 m/s^2
    acc = result["estimators"]["vt"]["sources"]["accel_bias_z"]
    assert 0.005 < abs(acc["slope"][2]) < 0.1
    saved = json.loads((tmp_path / "model_error.json").read_text())
    assert saved["estimators"]["vt"]["sources"]["mass"]["slope"] == mass["slope"]
    table = (tmp_path / "model_error.md").read_text()
    assert "| mass | vt |" in table and "| drag_fx | vt |" in table
