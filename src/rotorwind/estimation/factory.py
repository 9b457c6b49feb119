"""Build an estimator (and the vehicle model under it) from plain configs."""

from __future__ import annotations

from ..config import get, to_plain
from ..errors import ConfigError
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams
from .base import stack_logs
from .ekf import EKFConfig, KalmanBucyFilter
from .nn_model import network_model
from .vt import VariationalEstimator, VTConfig

ESTIMATORS = ("vt", "ekf", "ekf_scheduled")
COEFFICIENTS = ("networks", "analytic")


def coefficient_set(kind: str, params: VehicleParams, checkpoints=None):
    """The shipped (or given) networks, or the analytic models behind the same interface."""
    if kind == "networks":
        from ..surrogate.export import load_coefficient_set

        return load_coefficient_set(checkpoints, params)
    if kind == "analytic":
        from ..surrogate.coefficient_set import AnalyticCoefficientSet

        return AnalyticCoefficientSet(params)
    raise ConfigError("coefficients", f"unknown {kind!r}; one of {COEFFICIENTS}")


def build_estimator(est_cfg, params: VehicleParams, sensors: SensorNoise, coefs):
    est_cfg = to_plain(est_cfg)
    name = str(get(est_cfg, "name", "estimator."))
    model = network_model(params, coefs)
    if name == "vt":
        return VariationalEstimator(model, VTConfig.from_config(est_cfg))
    if name == "ekf":
        return KalmanBucyFilter(model, EKFConfig.from_config(est_cfg, sensors.state_sigma))
    if name == "ekf_scheduled":  # K from a table over (airspeed, altitude): ekf_scheduled.py
        from .ekf_scheduled import ScheduleConfig, ScheduledKalmanFilter

        ekf = EKFConfig.from_config(est_cfg, sensors.state_sigma)
        return ScheduledKalmanFilter(model, ekf, ScheduleConfig.from_config(est_cfg))
    raise ConfigError("estimator.name", f"unknown estimator {name!r}; one of {ESTIMATORS}")


def batch_for(estimator, logs):
    """Stack logs with the fields this estimator reads."""
    logs = list(logs) if not hasattr(logs, "t") else [logs]
    if estimator.name == "vt":
        truth = estimator.cfg.use_true_state and all(lg.state_true is not None for lg in logs)
        return stack_logs(logs, "state_true" if truth else "state", "accel")
    initial = "state_true" if estimator.cfg.initial_state == "truth" else None
    return stack_logs(logs, "state", "state", initial_field=initial)


def estimate(estimator, logs):
    """WindEstimate per log (a list); the logs are estimated as one batch."""
    return estimator.estimate_batch(batch_for(estimator, logs))
