"""Sensor model: additive white Gaussian noise on the state and on the accelerometer.

Paper values (MODELING.md section 8, paper's Results section): the KF measures the whole state
(C = I12) with standard deviations 0.1 m/s (u, v, w), 0.02 rad (phi, theta, psi), 0.03 rad/s
(p, q, r), 5 m (x, y) and 50 m (z); the VT sees all states exactly and a body-axis specific force
(accelerometer) with a 0.05 m/s^2 standard deviation.  The paper calls these numbers both "R"
and "standard deviations": they are simulated as sigma and the covariances are R = sigma^2.

A log keeps the noisy state in ``FlightLog.state`` and the exact one in ``state_true``;
``vt_uses_true_state`` tells the VT which one to read (`estimation.factory.vt_state_used`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from ..config import check_number, get, number, to_plain
from ..errors import ConfigError
from ..vehicle.dynamics import STATE_NAMES

#: Paper's standard deviations of the 12 measured states (SI units, rad).
PAPER_STATE_SIGMA = (0.1, 0.1, 0.1, 0.02, 0.02, 0.02, 0.03, 0.03, 0.03, 5.0, 5.0, 50.0)
PAPER_ACCEL_SIGMA = 0.05  # m/s^2

#: Config keys (conf/sensors/*.yaml) of the state sigmas and the state indices each one sets.
STATE_SIGMA_KEYS = {
    "velocity_sigma_mps": (0, 1, 2),
    "angle_sigma_rad": (3, 4, 5),
    "rate_sigma_radps": (6, 7, 8),
    "position_xy_sigma_m": (9, 10),
    "position_z_sigma_m": (11,),
}


#: Sensor-config overrides of a noise-free flight (every sigma 0; the estimators keep their R).
ZERO_NOISE = {
    "accel_sigma_mps2": 0.0,
    "velocity_sigma_mps": 0.0,
    "angle_sigma_rad": 0.0,
    "rate_sigma_radps": 0.0,
    "position_xy_sigma_m": 0.0,
    "position_z_sigma_m": 0.0,
}


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the measurement noise.

    accel_sigma: accelerometer (each body axis) [m/s^2].
    state_sigma: 12 values in STATE_NAMES order [m/s, rad, rad/s, m].
    vt_uses_true_state: the VT reads ``state_true`` (paper) instead of the noisy ``state``.
    """

    accel_sigma: float = PAPER_ACCEL_SIGMA
    state_sigma: tuple[float, ...] = PAPER_STATE_SIGMA
    vt_uses_true_state: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "accel_sigma", check_number("accel_sigma", self.accel_sigma, 0.0))
        object.__setattr__(self, "state_sigma", _state_sigma(self.state_sigma))
        if not isinstance(self.vt_uses_true_state, bool | np.bool_):
            raise ConfigError(
                "vt_uses_true_state", f"expected true or false, got {self.vt_uses_true_state!r}"
            )
        object.__setattr__(self, "vt_uses_true_state", bool(self.vt_uses_true_state))

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str = "sensors.") -> SensorNoise:
        """From the ``sensors`` config group (conf/sensors/paper.yaml); ``prefix`` names keys.

        Keys: accel_sigma_mps2, velocity_sigma_mps, angle_sigma_rad, rate_sigma_radps,
        position_xy_sigma_m, position_z_sigma_m (all >= 0, finite), vt_uses_true_state (bool).
        """
        cfg = to_plain(cfg)
        accel = number(cfg, "accel_sigma_mps2", prefix, lo=0.0)
        sigma = [0.0] * len(STATE_NAMES)
        for key, indices in STATE_SIGMA_KEYS.items():
            value = number(cfg, key, prefix, lo=0.0)
            for i in indices:
                sigma[i] = value
        flag = get(cfg, "vt_uses_true_state", prefix)
        if not isinstance(flag, bool):
            raise ConfigError(
                f"{prefix}vt_uses_true_state", f"expected true or false, got {flag!r}"
            )
        return cls(accel_sigma=accel, state_sigma=tuple(sigma), vt_uses_true_state=flag)

    # ----------------------------------------------------------------------------- noise
    def measure(
        self, state_true: np.ndarray, accel_true: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Noisy (state (N, 12), accel (N, 3)) from the exact ones (SI units, rad).

        Draw order is fixed (all state noise, then all accelerometer noise, standard normals of
        the full shapes, drawn even where a sigma is 0), so a seed reproduces bit for bit.
        """
        state_true = np.asarray(state_true, dtype=np.float64)
        accel_true = np.asarray(accel_true, dtype=np.float64)
        _check_shapes(state_true, accel_true)
        state_noise = rng.standard_normal(state_true.shape) * np.asarray(self.state_sigma)
        accel_noise = rng.standard_normal(accel_true.shape) * self.accel_sigma
        return state_true + state_noise, accel_true + accel_noise


def _state_sigma(values) -> tuple[float, ...]:
    """12 finite, non-negative standard deviations -> tuple of floats (ConfigError otherwise)."""
    values = tuple(np.asarray(values).ravel().tolist())
    if len(values) != len(STATE_NAMES):
        raise ConfigError("state_sigma", f"expected {len(STATE_NAMES)} values, got {len(values)}")
    return tuple(
        check_number(f"state_sigma[{i}] ({name})", v, 0.0)
        for i, (name, v) in enumerate(zip(STATE_NAMES, values, strict=True))
    )


def _check_shapes(state: np.ndarray, accel: np.ndarray) -> None:
    n = len(STATE_NAMES)
    if state.ndim < 1 or state.shape[-1] != n:
        raise ValueError(f"state_true: expected shape (N, {n}), got {state.shape}")
    if accel.shape != state.shape[:-1] + (3,):
        raise ValueError(f"accel_true: expected shape {state.shape[:-1] + (3,)}, got {accel.shape}")
