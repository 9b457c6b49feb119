"""Process models of the wind for the accelerometer-aided filter and smoother.

Each model is a linear time-invariant stochastic system per NED axis, s' = A s + noise, wind
= c s, discretised exactly (zero-order hold, Van Loan) at the filter's step:

- ``random_walk``              w' = eta,                    q_i [m^2/s^3] per axis;
- ``integrated_random_walk``   w'' = eta,                   q_i [m^2/s^5] per axis (a smooth
                                                             wind whose slope wanders);
- ``gauss_markov``             w = m + d, m' = eta_m, d' = -d/T + eta: sigma_i [m/s] the
                               stationary std of d, T [s], q_mean [m^2/s^3] of the mean;
- ``dryden``                   w = m + d with d the MIL-F-8785C shaping filters driven by white
                               noise: H_u = first order, tau = L/V; H_v, H_w = (1 + sqrt(3) tau
                               s)/(1 + tau s)^2; sigma_i [m/s], L [m] (one scale for all axes),
                               q_mean; V [m/s] the log's airspeed sets tau.  The longitudinal
                               form is put on the north axis, as the simulator's frozen
                               turbulence does (exact for flight along north, MODELING.md s.7).

Parameters are given for K candidates at once (arrays (K, d), natural units), so the
likelihood tuning evaluates a whole grid in one batched filter pass.  State order: axis by
axis, the mean (or the wind itself) first in each axis block.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from ..errors import ConfigError

MODELS = ("random_walk", "integrated_random_walk", "gauss_markov", "dryden")
AXES = "uvw"


@dataclass(frozen=True)
class Prior:
    """Initial uncertainty of the states that have no stationary law."""

    wind_sigma: float = 3.0  # m/s, std of the initial (mean) wind
    rate_sigma: float = 1.0  # m/s^2, std of the initial wind slope (integrated random walk)


def parameter_names(model: str) -> tuple[str, ...]:
    """The free constants of a model, in the order of its parameter vectors."""
    if model in ("random_walk", "integrated_random_walk"):
        return tuple(f"q_{a}" for a in AXES)
    if model == "gauss_markov":
        return (*(f"sigma_{a}" for a in AXES), "time_s", "q_mean")
    if model == "dryden":
        return (*(f"sigma_{a}" for a in AXES), "scale_m", "q_mean")
    raise ConfigError("estimator.wind_model", f"unknown {model!r}; one of {MODELS}")


def state_size(model: str) -> int:
    return {"random_walk": 3, "integrated_random_walk": 6, "gauss_markov": 6, "dryden": 8}[model]


def _axis_blocks(model: str, axis: int, theta: np.ndarray, airspeed: float, prior: Prior):
    """Continuous (A, Qc, c, P0) of one axis for K candidates: (K,k,k), (K,k,k), (K,k), (K,k,k)."""
    K = theta.shape[0]
    s0 = prior.wind_sigma**2
    if model == "random_walk":
        q = theta[:, axis]
        return (
            np.zeros((K, 1, 1)),
            q[:, None, None].copy(),
            np.ones((K, 1)),
            np.full((K, 1, 1), s0),
        )
    if model == "integrated_random_walk":
        A = np.zeros((K, 2, 2))
        A[:, 0, 1] = 1.0
        Qc = np.zeros((K, 2, 2))
        Qc[:, 1, 1] = theta[:, axis]
        c = np.tile([1.0, 0.0], (K, 1))
        P0 = np.tile(np.diag([s0, prior.rate_sigma**2]), (K, 1, 1))
        return A, Qc, c, P0
    sigma, qm = theta[:, axis], theta[:, 4]
    tau = theta[:, 3] if model == "gauss_markov" else theta[:, 3] / airspeed
    if model == "gauss_markov" or axis == 0:  # first-order: a Gauss-Markov process
        A = np.zeros((K, 2, 2))
        A[:, 1, 1] = -1.0 / tau
        Qc = np.zeros((K, 2, 2))
        Qc[:, 0, 0], Qc[:, 1, 1] = qm, 2.0 * sigma**2 / tau
        P0 = np.zeros((K, 2, 2))
        P0[:, 0, 0], P0[:, 1, 1] = s0, sigma**2
        return A, Qc, np.tile([1.0, 1.0], (K, 1)), P0
    # Second-order Dryden form in companion coordinates, unit-intensity noise: the stationary
    # covariance is diag(tau^3 / 4, tau / 4) and the output (x1 + sqrt(3) tau x2) / tau^2 has
    # variance 1 / tau, so the gain sigma sqrt(tau) gives the stationary std sigma.
    A = np.zeros((K, 3, 3))
    A[:, 1, 2] = 1.0
    A[:, 2, 1] = -1.0 / tau**2
    A[:, 2, 2] = -2.0 / tau
    Qc = np.zeros((K, 3, 3))
    Qc[:, 0, 0], Qc[:, 2, 2] = qm, 1.0
    gain = sigma * np.sqrt(tau)
    c = np.stack([np.ones(K), gain / tau**2, gain * np.sqrt(3.0) / tau], -1)
    P0 = np.zeros((K, 3, 3))
    P0[:, 0, 0], P0[:, 1, 1], P0[:, 2, 2] = s0, tau**3 / 4, tau / 4
    return A, Qc, c, P0


def van_loan(A: np.ndarray, Qc: np.ndarray, dt: float):
    """Exact discretisation (F, Q) of s' = A s + w, E[w w^T] = Qc delta, over dt (batched)."""
    n = A.shape[-1]
    M = np.zeros((*A.shape[:-2], 2 * n, 2 * n))
    M[..., :n, :n] = -A * dt
    M[..., :n, n:] = Qc * dt
    M[..., n:, n:] = np.swapaxes(A, -1, -2) * dt
    E = expm(M)
    F = np.swapaxes(E[..., n:, n:], -1, -2)
    Q = F @ E[..., :n, n:]
    return F, 0.5 * (Q + np.swapaxes(Q, -1, -2))


@dataclass
class Discrete:
    """K candidates: s_n+1 = F s_n + e, e ~ N(0, Q); wind = C s; s_0 ~ N(0, P0)."""

    F: np.ndarray  # (K, n, n)
    Q: np.ndarray  # (K, n, n)
    C: np.ndarray  # (K, 3, n)
    P0: np.ndarray  # (K, n, n)


_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)


def _transition(A: np.ndarray, s: np.ndarray) -> np.ndarray:
    """e^(A s) (K, S, k, k) of the axis blocks' A (K, k, k) at times s (S,), in closed form.

    Every block is built from four kinds: a constant (0), an integrator pair ([[0, 1], [0,
    0]]), a first-order lag (-1/tau) and the Dryden companion pair with the double pole
    -1/tau ([[0, 1], [-1/tau^2, -2/tau]]); `van_loan` (scipy expm) is the check in the tests.
    """
    K, k = A.shape[0], A.shape[-1]
    s = s[None, :]
    out = np.zeros((K, s.shape[1], k, k))
    i = 0
    while i < k:
        pair = i + 1 < k and np.all(A[:, i, i + 1] == 1.0)
        if pair:
            lam = -0.5 * A[:, i + 1, i + 1][:, None]  # 0 for the integrator pair
            e = np.exp(-lam * s)
            ls = lam * s
            out[:, :, i, i] = e * (1 + ls)
            out[:, :, i, i + 1] = e * s
            out[:, :, i + 1, i] = -e * lam * ls
            out[:, :, i + 1, i + 1] = e * (1 - ls)
            i += 2
        else:
            out[:, :, i, i] = np.exp(A[:, i, i][:, None] * s)
            i += 1
    return out


def discretise_axis(A: np.ndarray, Qc: np.ndarray, dt: float):
    """(F, Q) of one axis block: F = e^(A dt), Q = int_0^dt e^(A s) Qc e^(A^T s) ds by 8-point
    Gauss-Legendre (the integrand is exponentials times quadratics in s: exact to round-off
    for dt up to ~tau)."""
    s = 0.5 * dt * (_GL_NODES + 1.0)
    Phi = _transition(A, s)  # (K, 8, k, k)
    Q = np.einsum("q,kqij,kjl,kqml->kim", 0.5 * dt * _GL_WEIGHTS, Phi, Qc, Phi)
    F = _transition(A, np.array([dt]))[:, 0]
    return F, 0.5 * (Q + np.swapaxes(Q, -1, -2))


def discretise(
    model: str, theta: np.ndarray, dt: float, airspeed: float, prior: Prior = Prior()
) -> Discrete:
    """F, Q, C, P0 for K parameter sets theta (K, d) [natural units] at step dt [s]."""
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    if theta.shape[1] != len(parameter_names(model)):
        raise ConfigError("estimator.wind_params", f"{model} takes {parameter_names(model)}")
    if not np.all(np.isfinite(theta)) or np.any(theta <= 0):
        raise ConfigError("estimator.wind_params", f"must be finite and > 0, got {theta}")
    K, n = theta.shape[0], state_size(model)
    F, Q = np.zeros((K, n, n)), np.zeros((K, n, n))
    C, P0 = np.zeros((K, 3, n)), np.zeros((K, n, n))
    i = 0
    for axis in range(3):
        A, Qc, c, p0 = _axis_blocks(model, axis, theta, airspeed, prior)
        k = A.shape[-1]
        blk = slice(i, i + k)
        F[:, blk, blk], Q[:, blk, blk] = discretise_axis(A, Qc, dt)
        C[:, axis, blk], P0[:, blk, blk] = c, p0
        i += k
    return Discrete(F, Q, C, P0)
