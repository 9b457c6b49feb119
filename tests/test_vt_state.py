"""Issue 13.2: the VT records the state it actually read, and a log without the true state
either falls back to the measured one with a logged notice or is refused, as configured."""

from __future__ import annotations

import dataclasses
import logging

import numpy as np
import pytest
from flight_fixtures import conf_yaml, short_flight

from rotorwind.errors import ConfigError, LogFormatError
from rotorwind.estimation.factory import build_estimator, estimate
from rotorwind.estimation.vt import VTConfig
from rotorwind.flight.sensors import SensorNoise
from rotorwind.surrogate.coefficient_set import AnalyticCoefficientSet
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture(scope="module")
def log():
    """1 s in a steady wind with the paper's noise: state and state_true differ."""
    return short_flight(1.0, {"mean_mps": [1.0, 0.0, 0.0]}, noise=True)


def _vt(**overrides):
    params = default_vehicle()
    cfg = conf_yaml("estimator/vt.yaml")
    cfg.update({"accel_sigma_mps2": 0.05, "use_true_state": True, **overrides})
    return build_estimator(cfg, params, SensorNoise(), AnalyticCoefficientSet(params))


def test_state_used_recorded(log):
    (est,) = estimate(_vt(), log)
    assert est.diagnostics["state_used"] == "true"
    assert est.config["state_used"] == "true"
    (meas,) = estimate(_vt(use_true_state=False), log)
    assert meas.diagnostics["state_used"] == "measured"
    # the two runs read different states, so the estimates differ (noise 0.1 m/s on u, v, w)
    assert np.abs(est.wind - meas.wind).max() > 1e-3


def test_missing_truth_falls_back_with_notice(log, caplog):
    table_like = dataclasses.replace(log, state_true=None)
    with caplog.at_level(logging.WARNING, logger="rotorwind.estimation.factory"):
        (est,) = estimate(_vt(), table_like)
    notices = [r for r in caplog.records if "measured state" in r.getMessage()]
    assert len(notices) == 1  # one line, not one per call site
    assert est.diagnostics["state_used"] == "measured"
    assert est.config["use_true_state"] is True and est.config["state_used"] == "measured"
    # the fallback is exactly the measured-state run
    (meas,) = estimate(_vt(use_true_state=False), log)
    np.testing.assert_array_equal(est.wind, meas.wind)


def test_missing_truth_refused_when_configured(log):
    table_like = dataclasses.replace(log, state_true=None)
    with pytest.raises(LogFormatError, match="vt_uses_true_state=false"):
        estimate(_vt(missing_true_state="error"), table_like)


def test_missing_true_state_key_checked():
    cfg = conf_yaml("estimator/vt.yaml")
    cfg.update(accel_sigma_mps2=0.05, use_true_state=True, missing_true_state="ignore")
    with pytest.raises(ConfigError, match="estimator.missing_true_state"):
        VTConfig.from_config(cfg)


def test_from_config_metric_default_is_the_dataclass_default():
    cfg = conf_yaml("estimator/vt.yaml")
    cfg.update(accel_sigma_mps2=0.05, use_true_state=True)
    del cfg["metric"]
    assert VTConfig.from_config(cfg).metric == VTConfig.metric == "gauss_newton"
