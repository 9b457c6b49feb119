"""Build an estimator (and the vehicle model under it) from plain configs."""

from __future__ import annotations

import logging

from ..config import get, to_plain
from ..errors import ConfigError, LogFormatError
from ..flight.sensors import SensorNoise
from ..vehicle.params import VehicleParams
from .base import stack_logs
from .ekf import EKFConfig, KalmanBucyFilter
from .nn_model import network_model
from .vt import VariationalEstimator, VTConfig

ESTIMATORS = ("vt", "ekf", "ekf_scheduled", "ekf_accel", "smoother")
ACCEL_AIDED = ("ekf_accel", "smoother")  # read the measured state and the accelerometer
COEFFICIENTS = ("networks", "analytic")
_log = logging.getLogger(__name__)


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
    """The estimator named by est_cfg['name'] (vt, ekf, ekf_scheduled, ekf_accel, smoother) on the
    vehicle's network model f_NN."""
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
    if name in ACCEL_AIDED:  # ekf_accel.py, smoother.py
        from .ekf_accel import AccelFilterConfig, AccelKalmanFilter
        from .smoother import WindSmoother

        cfg = AccelFilterConfig.from_config(est_cfg, sensors.state_sigma)
        return (WindSmoother if name == "smoother" else AccelKalmanFilter)(model, cfg)
    raise ConfigError("estimator.name", f"unknown estimator {name!r}; one of {ESTIMATORS}")


def vt_state_used(estimator, logs) -> str:
    """'true' or 'measured': the state the VT is evaluated at on these logs.

    use_true_state asks for the exact state (the paper's setting); a log without it (CSV,
    Parquet, a real flight) falls back to the measured state with a logged notice, or is
    refused when ``missing_true_state: error``.
    """
    if not estimator.cfg.use_true_state:
        return "measured"
    if all(lg.state_true is not None for lg in logs):
        return "true"
    if estimator.cfg.missing_true_state == "error":
        raise LogFormatError(
            "the VT is set to read the true state (use_true_state) but the log has none; "
            "set sensors.vt_uses_true_state=false, or estimator.missing_true_state=measured"
        )
    _log.warning("VT: the log has no true state; the VT reads the measured state instead")
    return "measured"


def _batch(estimator, logs):
    """(Batch, state_used) for this estimator; state_used is None except for the VT."""
    logs = list(logs) if not hasattr(logs, "t") else [logs]
    if estimator.name == "vt":
        used = vt_state_used(estimator, logs)
        return stack_logs(logs, "state_true" if used == "true" else "state", "accel"), used
    if estimator.name in ACCEL_AIDED:
        return stack_logs(logs, "state", "accel"), None
    initial = "state_true" if estimator.cfg.initial_state == "truth" else None
    return stack_logs(logs, "state", "state", initial_field=initial), None


def batch_for(estimator, logs):
    """Stack logs with the fields this estimator reads."""
    return _batch(estimator, logs)[0]


def estimate(estimator, logs):
    """WindEstimate per log (a list); the logs are estimated as one batch.

    A VT estimate records the state it actually read: diagnostics and config
    ``state_used`` = 'true' | 'measured'.
    """
    batch, used = _batch(estimator, logs)
    out = estimator.estimate_batch(batch)
    if used is not None:
        for est in out:
            est.diagnostics["state_used"] = used
            est.config = {**est.config, "state_used": used}
    return out
