"""Level-flight trim: attitude and the four controls that zero the accelerations."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..errors import TrimError
from .dynamics import VehicleModel, attitude_trig, rotation_body_to_ned


@dataclass(frozen=True)
class Trim:
    speed: float  # m/s, ground speed along north (= airspeed in still air)
    altitude: float  # m
    state: tuple  # 12 components
    controls: tuple  # (dA, dB, dC, dP) rad
    residual_norm: float  # |x_dot[0:9]| at the solution
    aux: dict  # v_R, k, gamma, alpha, power ... at the solution

    @property
    def theta(self) -> float:
        return self.state[4]


def _state(phi, theta, speed, altitude):
    """Body velocities of a level flight north at `speed` with attitude (phi, theta, psi=0)."""
    R = rotation_body_to_ned(attitude_trig(phi, theta, 0.0))
    u, v, w = (R[0][i] * speed for i in range(3))  # R_ib^T (V, 0, 0)
    return (u, v, w, phi, theta, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -altitude)


def trim_level(
    model: VehicleModel,
    speed: float,
    altitude: float = 100.0,
    wind=(0.0, 0.0, 0.0),
    tol: float = 1e-8,
) -> Trim:
    """Solve for (phi, theta, dA, dB, dC, dP) with zero body accelerations and rates.

    Starts from theta ~ -0.5 deg per m/s (a start from hover diverges at speed, MODELING s.6),
    least squares first, then Newton polish to round-off.
    """

    def res(z):
        x = _state(z[0], z[1], speed, altitude)
        xd = model.rhs(x, tuple(z[2:]), wind)
        return np.array(xd[0:3] + xd[6:9])

    z0 = np.array([0.0, math.radians(-0.5 * speed), 0.0, 0.0, math.radians(23.0), 0.0])
    sol = least_squares(res, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    z = sol.x
    for _ in range(5):  # Newton polish with a centred-difference Jacobian
        r = res(z)
        if np.linalg.norm(r) < tol * 1e-3:
            break
        J = np.empty((6, 6))
        for j in range(6):
            h = 1e-6
            e = np.zeros(6)
            e[j] = h
            J[:, j] = (res(z + e) - res(z - e)) / (2 * h)
        z = z - np.linalg.solve(J, r)
    x = _state(z[0], z[1], speed, altitude)
    xd, _, aux = model.evaluate(x, tuple(z[2:]), wind)
    norm = float(np.linalg.norm(xd[:9]))
    if not norm < tol:
        raise TrimError(f"level trim at {speed} m/s did not converge: residual {norm:.3e} > {tol}")
    return Trim(speed, altitude, x, tuple(float(c) for c in z[2:]), norm, aux)
