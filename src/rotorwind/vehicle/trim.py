"""Trims: attitude and the four controls that zero (or prescribe) the accelerations.

`trim_level` is the paper's level flight north (the five cases). `trim_flight` is the general
steady or quasi-steady flight of a flight plan: ground speed V along the heading psi, climb rate
c, constant yaw rate omega (a coordinated turn: the track turns with the heading) and along-path
acceleration a (a speed ramp), derived in its docstring.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from ..constants import G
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


@dataclass(frozen=True)
class FlightCondition:
    """A trim target: ground speed [m/s], heading [rad], climb rate [m/s], yaw rate [rad/s],
    along-path acceleration [m/s^2], rate of change of the climb rate [m/s^2]."""

    speed: float
    heading: float = 0.0
    climb: float = 0.0
    yaw_rate: float = 0.0
    accel: float = 0.0
    climb_accel: float = 0.0


def _rates(phi, theta, omega):
    """Body rates (p, q, r) of Euler rates (0, 0, omega): p = -s_theta omega,
    q = s_phi c_theta omega, r = c_phi c_theta omega (phi and theta held)."""
    st, ct = math.sin(theta), math.cos(theta)
    return (-st * omega, math.sin(phi) * ct * omega, math.cos(phi) * ct * omega)


def _flight_state(phi, theta, fc: FlightCondition, altitude):
    """State of flight `fc` at attitude (phi, theta, heading): ground velocity
    V_ned = (Vh cos psi, Vh sin psi, -c), Vh = sqrt(V^2 - c^2), rotated into body axes."""
    vh = math.sqrt(fc.speed**2 - fc.climb**2)
    R = rotation_body_to_ned(attitude_trig(phi, theta, fc.heading))
    vn = (vh * math.cos(fc.heading), vh * math.sin(fc.heading), -fc.climb)
    u, v, w = (sum(R[k][i] * vn[k] for k in range(3)) for i in range(3))
    p, q, r = _rates(phi, theta, fc.yaw_rate)
    return (u, v, w, phi, theta, fc.heading, p, q, r, 0.0, 0.0, -altitude), R


def required_body_accel(x, R, fc: FlightCondition):
    """d/dt of the body velocity that flight `fc` needs [m/s^2]: R^T A_ned - omega_b x v_b,
    with A_ned = d/dt V_ned = (Vh' c_psi - Vh omega s_psi, Vh' s_psi + Vh omega c_psi, -c'),
    Vh' = (V a - c c') / Vh (a: speed ramp, c': climb-rate ramp, omega: yaw rate)."""
    vh = math.sqrt(fc.speed**2 - fc.climb**2)
    vh_dot = (fc.speed * fc.accel - fc.climb * fc.climb_accel) / vh
    cp, sp = math.cos(fc.heading), math.sin(fc.heading)
    a_ned = (
        vh_dot * cp - vh * fc.yaw_rate * sp,
        vh_dot * sp + vh * fc.yaw_rate * cp,
        -fc.climb_accel,
    )
    u, v, w, p, q, r = x[0], x[1], x[2], x[6], x[7], x[8]
    cross = (q * w - r * v, r * u - p * w, p * v - q * u)
    return tuple(sum(R[k][i] * a_ned[k] for k in range(3)) - cross[i] for i in range(3))


def trim_flight(
    model: VehicleModel,
    fc: FlightCondition,
    altitude: float = 100.0,
    wind=(0.0, 0.0, 0.0),
    tol: float = 1e-8,
) -> Trim:
    """Solve (phi, theta, dA, dB, dC, dP) for flight `fc`: body-velocity derivatives equal to
    `required_body_accel` and zero angular accelerations (rates held constant by `_rates`).

    Six equations, six unknowns; the bank of a turn is an output (the centripetal force
    Vh omega comes from tilting the thrust). Level flight (fc = V, psi 0) is `trim_level`'s
    problem. Starts from theta ~ -0.5 deg per m/s minus the acceleration tilt, phi from the
    turn's load factor, then least squares (MODELING s.6) and a Newton polish.
    """
    if not abs(fc.climb) < fc.speed:
        raise TrimError(f"climb rate {fc.climb} m/s must be below the speed {fc.speed} m/s")

    def res(z):
        x, R = _flight_state(z[0], z[1], fc, altitude)
        xd = model.rhs(x, tuple(z[2:]), wind)
        need = required_body_accel(x, R, fc)
        return np.array([xd[i] - need[i] for i in range(3)] + list(xd[6:9]))

    phi0 = math.atan(fc.speed * fc.yaw_rate / G)
    theta0 = math.radians(-0.5 * fc.speed) - math.atan(fc.accel / G)
    z0 = np.array([phi0, theta0, 0.0, 0.0, math.radians(23.0), 0.0])
    sol = least_squares(res, z0, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15, max_nfev=2000)
    z = _newton_polish(res, sol.x, tol)
    x, _ = _flight_state(z[0], z[1], fc, altitude)
    norm = float(np.linalg.norm(res(z)))
    if not norm < tol:
        raise TrimError(f"trim of {fc} did not converge: residual {norm:.3e} > {tol}")
    _, _, aux = model.evaluate(x, tuple(z[2:]), wind)
    return Trim(fc.speed, altitude, x, tuple(float(c) for c in z[2:]), norm, aux)


def _newton_polish(res, z, tol):
    """A few Newton steps with a centred-difference Jacobian (least squares stops early)."""
    for _ in range(5):
        r = res(z)
        if np.linalg.norm(r) < tol * 1e-3:
            break
        J = np.empty((6, 6))
        for j in range(6):
            e = np.zeros(6)
            e[j] = 1e-6
            J[:, j] = (res(z + e) - res(z - e)) / 2e-6
        z = z - np.linalg.solve(J, r)
    return z
