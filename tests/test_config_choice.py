"""`config.choice`: every enumerated estimator key refuses an unknown value by name, and the VT's
optional ones fall back to their defaults."""

from __future__ import annotations

import pytest
from flight_fixtures import conf_yaml

from rotorwind import config
from rotorwind.errors import ConfigError
from rotorwind.estimation.ekf import EKFConfig
from rotorwind.estimation.vt import VTConfig
from rotorwind.flight.sensors import PAPER_STATE_SIGMA

SENSORS = conf_yaml("sensors/paper.yaml")
VT = {  # conf/estimator/vt.yaml with its two sensor interpolations resolved
    **conf_yaml("estimator/vt.yaml"),
    "accel_sigma_mps2": SENSORS["accel_sigma_mps2"],
    "use_true_state": SENSORS["vt_uses_true_state"],
}


@pytest.mark.parametrize(
    "key", ["wind_model", "measurement_intensity", "jacobian", "solver", "initial_state"]
)
def test_ekf_keys_refused_by_name(key):
    with pytest.raises(ConfigError, match=f"estimator.{key}.*unknown 'nope'"):
        EKFConfig.from_config({**conf_yaml("estimator/ekf.yaml"), key: "nope"}, PAPER_STATE_SIGMA)


@pytest.mark.parametrize("key", ["costate", "solver", "metric", "missing_true_state"])
def test_vt_keys_refused_by_name(key):
    with pytest.raises(ConfigError, match=f"estimator.{key}.*unknown 'nope'"):
        VTConfig.from_config({**VT, key: "nope"})


def test_vt_optional_keys_default():
    cfg = {
        k: v
        for k, v in VT.items()
        if k not in ("metric", "missing_true_state", "batch_network_dtype")
    }
    vt = VTConfig.from_config(cfg)
    assert (vt.metric, vt.missing_true_state, vt.batch_network_dtype) == (
        VTConfig.metric,
        VTConfig.missing_true_state,
        VTConfig.batch_network_dtype,
    )


def test_required_key_missing():
    with pytest.raises(ConfigError, match="x.mode.*missing"):
        config.choice({}, "mode", ("a", "b"), "x.")
    assert config.choice({}, "mode", ("a", "b"), "x.", default="b") == "b"


def test_vt_unknown_key_refused_by_name():
    """A renamed or misspelt key (session 7 renamed batch_kernel to kernel) is an error, not
    silently its default."""
    with pytest.raises(ConfigError, match="estimator.batch_kernel.*unknown key"):
        VTConfig.from_config({**VT, "batch_kernel": "torch"})
    assert VTConfig.from_config({**VT, "kernel": "torch"}).kernel == "torch"
