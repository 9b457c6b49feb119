"""Sensor noise model (MODELING.md section 8) and its config group conf/sensors/paper.yaml."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from rotorwind.errors import ConfigError
from rotorwind.flight.sensors import PAPER_STATE_SIGMA, SensorNoise
from rotorwind.paths import CONF_DIR

N = 200_000


def paper_cfg() -> dict:
    return yaml.safe_load((CONF_DIR / "sensors" / "paper.yaml").read_text())


def test_paper_config_gives_paper_values():
    noise = SensorNoise.from_config(paper_cfg())
    assert noise == SensorNoise()
    assert noise.accel_sigma == 0.05
    assert noise.state_sigma == (0.1,) * 3 + (0.02,) * 3 + (0.03,) * 3 + (5.0, 5.0, 50.0)
    assert noise.vt_uses_true_state is True


@pytest.mark.parametrize(
    ("key", "value", "pattern"),
    [
        ("accel_sigma_mps2", -0.1, "'sensors.accel_sigma_mps2': must be >= 0.0"),
        ("angle_sigma_rad", math.nan, "'sensors.angle_sigma_rad': must be finite"),
        ("position_z_sigma_m", "50", "'sensors.position_z_sigma_m': expected a number"),
        ("vt_uses_true_state", "yes", "'sensors.vt_uses_true_state': expected true or false"),
    ],
)
def test_bad_config_values(key, value, pattern):
    cfg = paper_cfg()
    cfg[key] = value
    with pytest.raises(ConfigError, match=pattern):
        SensorNoise.from_config(cfg)


def test_missing_config_key_and_direct_construction():
    cfg = paper_cfg()
    del cfg["rate_sigma_radps"]
    with pytest.raises(ConfigError, match="'sensors.rate_sigma_radps': missing"):
        SensorNoise.from_config(cfg)
    with pytest.raises(ConfigError, match=r"state_sigma\[11\] \(z\)"):
        SensorNoise(state_sigma=PAPER_STATE_SIGMA[:-1] + (-1.0,))
    with pytest.raises(ConfigError, match="expected 12 values"):
        SensorNoise(state_sigma=(0.1,) * 11)


def test_noise_std_matches_sigma():
    noise = SensorNoise()
    state = np.tile(np.linspace(-1.0, 1.0, 12), (N, 1))
    accel = np.tile([1.0, 2.0, -9.8], (N, 1))
    s_meas, a_meas = noise.measure(state, accel, np.random.default_rng(7))
    np.testing.assert_allclose((s_meas - state).std(axis=0), noise.state_sigma, rtol=0.03)
    np.testing.assert_allclose((a_meas - accel).std(axis=0), noise.accel_sigma, rtol=0.03)
    assert np.abs((s_meas - state).mean(axis=0) / noise.state_sigma).max() < 0.03


def test_same_seed_same_noise_bit_for_bit():
    noise = SensorNoise()
    state, accel = np.zeros((500, 12)), np.zeros((500, 3))
    a = noise.measure(state, accel, np.random.default_rng(123))
    b = noise.measure(state, accel, np.random.default_rng(123))
    c = noise.measure(state, accel, np.random.default_rng(124))
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_measure_rejects_bad_shapes():
    with pytest.raises(ValueError, match="state_true"):
        SensorNoise().measure(np.zeros((5, 11)), np.zeros((5, 3)), np.random.default_rng(0))
    with pytest.raises(ValueError, match="accel_true"):
        SensorNoise().measure(np.zeros((5, 12)), np.zeros((4, 3)), np.random.default_rng(0))


def test_from_omegaconf_group():
    from omegaconf import OmegaConf

    cfg = OmegaConf.create({"sensors": OmegaConf.load(CONF_DIR / "sensors" / "paper.yaml")})
    assert SensorNoise.from_config(cfg.sensors) == SensorNoise()
