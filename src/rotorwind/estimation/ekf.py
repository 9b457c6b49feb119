"""Extended steady-state Kalman-Bucy filter with the wind as augmented state (Eqs. 29-35).

    x_a = (x, w),   x_dot = f_NN(x, u, w),   w_dot = -w / T_w (or 0, a random walk),   z = x + xi

A, H = df/dx, df/dw at the current estimate (autograd; centred differences optional); the gain
K = P C^T R^-1 comes from the algebraic Riccati equation
A_a P + P A_a^T - P C^T R^-1 C P + Q_a = 0 solved by scipy.linalg.solve_continuous_are, with
Q_a = blockdiag(H V H^T + Q_x, Q_w): V = diag(sigma_turb^2) is the paper's turbulence term F V F^T
(F = H: turbulence enters the dynamics as wind does), Q_w the wind-state process noise.  Without
Q_w the wind modes are unreachable and their steady gain is zero (MODELING.md s.10); Q_x, a small
state process noise, keeps the position and heading integrators stabilisable so the Riccati
problem has its stabilising solution.

K, A, H are refreshed when any state (velocities, angles, rates, wind estimate) moves more than
`refresh_threshold` of its reference value (V_f for velocities and wind, pi/2 for angles,
0.01 V_f / D for rates) from the last linearisation point.  Eq. (35) is integrated with RK4 at
the log rate; measurements at the half step are linearly interpolated, controls held.
R is the measurement-noise intensity of the continuous filter: sigma^2 dt for samples of
variance sigma^2 every dt (configurable, `measurement_intensity`).  A sample
with a non-finite measurement contributes no innovation: the filter predicts through the gap.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass

import numpy as np
import torch
from scipy.linalg import solve_continuous_are

from .. import config as C
from ..errors import ConfigError, RotorwindError
from ..vehicle.linear import batched_jacobian
from .base import Batch, WindEstimate, hold_last

WIND_MODELS = ("random_walk", "gauss_markov")
JACOBIANS = ("autograd", "central_difference")
INTENSITIES = ("sigma2_dt", "sigma2")


@dataclass(frozen=True)
class EKFConfig:
    state_sigma: tuple  # 12 measurement sigmas (R = sigma^2)
    turbulence_sigma: tuple = (0.2, 0.2, 0.2)  # m/s, V of Eq. (33)
    wind_model: str = "random_walk"
    wind_process_sigma: float = 0.5  # m/s/sqrt(s): sqrt of the wind-state noise intensity
    gauss_markov_time: float = 10.0  # s, T_w of the first-order Gauss-Markov wind model
    state_process_sigma: tuple = (1e-3,) * 3 + (1e-4,) * 3 + (1e-2,) * 6
    refresh_threshold: float = 0.05  # paper: 5 %
    rate_ref_factor: float = 0.01  # rate reference = factor * V_f / D (as the LQR)
    jacobian: str = "autograd"
    measurement_intensity: str = "sigma2_dt"

    @classmethod
    def from_config(cls, cfg, state_sigma, prefix: str = "estimator.") -> EKFConfig:
        cfg = C.to_plain(cfg)
        wm = str(C.get(cfg, "wind_model", prefix))
        if wm not in WIND_MODELS:
            raise ConfigError(prefix + "wind_model", f"unknown {wm!r}; one of {WIND_MODELS}")
        intensity = str(C.get(cfg, "measurement_intensity", prefix))
        if intensity not in INTENSITIES:
            raise ConfigError(
                prefix + "measurement_intensity", f"unknown {intensity!r}; one of {INTENSITIES}"
            )
        jac = str(C.get(cfg, "jacobian", prefix))
        if jac not in JACOBIANS:
            raise ConfigError(prefix + "jacobian", f"unknown {jac!r}; one of {JACOBIANS}")
        return cls(
            state_sigma=tuple(float(s) for s in state_sigma),
            turbulence_sigma=C.vector(cfg, "turbulence_sigma_mps", 3, prefix, lo=0.0),
            wind_model=wm,
            wind_process_sigma=C.positive(cfg, "wind_process_sigma", prefix),
            gauss_markov_time=C.positive(cfg, "gauss_markov_time_s", prefix),
            state_process_sigma=C.vector(
                cfg, "state_process_sigma", 12, prefix, lo=0.0, strict_lo=True
            ),
            refresh_threshold=C.positive(cfg, "refresh_threshold", prefix),
            rate_ref_factor=C.positive(cfg, "rate_ref_factor", prefix),
            jacobian=jac,
            measurement_intensity=intensity,
        )


def kalman_bucy_gain(A, C, Q, R):
    """Steady-state gain K = P C^T R^-1 with A P + P A^T - P C^T R^-1 C P + Q = 0 (Eq. 33)."""
    try:
        P = solve_continuous_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RotorwindError(f"EKF: Riccati equation has no stabilising solution ({exc})") from exc
    return P @ C.T @ np.linalg.inv(R), P


class KalmanBucyFilter:
    """Steady-state extended Kalman-Bucy filter, batched over flights."""

    name = "ekf"

    def __init__(self, model, cfg: EKFConfig):
        self.model, self.cfg = model, cfg
        if any(s <= 0 for s in cfg.state_sigma):
            raise ConfigError("sensors", "every state sigma must be > 0 for the EKF's R")
        self.sigma2 = np.square(cfg.state_sigma)
        self.set_sample_time(1.0)
        self.C = np.hstack([np.eye(12), np.zeros((12, 3))])
        self.wind_decay = 1.0 / cfg.gauss_markov_time if cfg.wind_model == "gauss_markov" else 0.0

    def set_sample_time(self, dt: float) -> None:
        """R of the continuous filter.  Samples every dt with variance sigma^2 carry the
        information of continuous white noise of intensity sigma^2 dt ("sigma2_dt", default);
        "sigma2" uses sigma^2 itself as the intensity (R literally from the paper's values),
        which weighs the measurements 1/dt times less."""
        scale = dt if self.cfg.measurement_intensity == "sigma2_dt" else 1.0
        self.R = np.diag(self.sigma2 * scale)

    # -- linearisation and gain ---------------------------------------------------------------
    def _jacobians(self, x, u, w):
        """A (12,12), H (12,3) of f_NN at one point (1-D tensors)."""
        if self.cfg.jacobian == "autograd":
            with torch.enable_grad():
                _, (A, _, H) = batched_jacobian(self.model.rhs, [x, u, w], 12)
            return A.numpy(), H.numpy()
        # The paper's centred differences, all perturbations in one batched model call.
        z = torch.cat([x, w])
        h = 1e-6 * torch.clamp(z.abs(), min=1.0)
        pert = torch.cat([torch.diag(h), -torch.diag(h)])  # (30, 15)
        pts = z + pert
        f = self.model.rhs(pts[:, :12], u.expand(30, 4), pts[:, 12:])
        J = ((f[:15] - f[15:]) / (2 * h[:, None])).T.numpy()
        return J[:, :12], J[:, 12:]

    def gain(self, A: np.ndarray, H: np.ndarray):
        """Steady-state K (15, 12) and P (15, 15) of the augmented linear system."""
        Aa = np.zeros((15, 15))
        Aa[:12, :12], Aa[:12, 12:] = A, H
        Aa[12:, 12:] = -self.wind_decay * np.eye(3)
        Q = np.zeros((15, 15))
        Q[:12, :12] = H @ np.diag(np.square(self.cfg.turbulence_sigma)) @ H.T
        Q[:12, :12] += np.diag(np.square(self.cfg.state_process_sigma))
        Q[12:, 12:] = self.cfg.wind_process_sigma**2 * np.eye(3)
        return kalman_bucy_gain(Aa, self.C, Q, self.R)

    # -- filter --------------------------------------------------------------------------------
    def _scales(self, x0, u0):
        with torch.no_grad():
            vf = float(self.model.evaluate(x0, u0, torch.zeros(3, dtype=x0.dtype))[2]["Vf"])
        rate = self.cfg.rate_ref_factor * vf / self.model.params.diameter
        return np.array([vf] * 3 + [math.pi / 2] * 3 + [rate] * 3 + [vf] * 3)

    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        start = time.perf_counter()
        env = getattr(self.model.loads, "envelope", None)
        if env is not None:
            env.reset()
        B, N = b.valid.shape
        self.set_sample_time(b.dt)
        z = hold_last(b.meas, b.valid)
        u = hold_last(b.controls, b.valid)
        valid = b.valid.to(torch.float64).unsqueeze(-1)
        dt = b.dt
        xe = z[:, 0].clone()  # x_e(0) = x(0) (first valid measurement)
        we = torch.zeros(B, 3, dtype=torch.float64)
        scales = self._scales(xe[0], u[0, 0])
        K = torch.zeros(B, 15, 12, dtype=torch.float64)
        Pww = np.zeros((B, 3, 3))
        lin_pt = [None] * B
        refreshes = np.zeros(B, dtype=int)
        wind = np.zeros((B, N, 3))
        pvar = np.zeros((B, N, 3))
        innov = np.zeros((B, N))

        def refresh(i, n):
            A, H = self._jacobians(xe[i], u[i, n], we[i])
            Ki, P = self.gain(A, H)
            K[i] = torch.from_numpy(Ki)
            Pww[i] = P[12:, 12:]
            lin_pt[i] = np.concatenate([xe[i, :9].numpy(), we[i].numpy()])
            refreshes[i] += 1

        def deriv(x, w, un, zz, ok):
            f = self.model.rhs(x, un, w)
            e = (zz - x) * ok
            corr = torch.einsum("bij,bj->bi", K, e)
            return f + corr[:, :12], corr[:, 12:] - self.wind_decay * w

        with torch.no_grad():
            for i in range(B):
                refresh(i, 0)
            refreshes[:] = 0  # the initial design is not a refresh
            for n in range(N):
                wind[:, n] = we.numpy()
                pvar[:, n] = np.diagonal(Pww, axis1=1, axis2=2)
                innov[:, n] = ((z[:, n] - xe) * valid[:, n]).norm(dim=-1).numpy()
                pt = np.concatenate([xe[:, :9].numpy(), we.numpy()], axis=1)
                for i in range(B):
                    if np.max(np.abs(pt[i] - lin_pt[i]) / scales) > self.cfg.refresh_threshold:
                        refresh(i, n)
                if n == N - 1:
                    break
                un, z0, z1 = u[:, n], z[:, n], z[:, n + 1]
                ok0, ok1 = valid[:, n], valid[:, n + 1]
                zm, okm = (z0 + z1) / 2, ok0 * ok1
                k1 = deriv(xe, we, un, z0, ok0)
                k2 = deriv(xe + dt / 2 * k1[0], we + dt / 2 * k1[1], un, zm, okm)
                k3 = deriv(xe + dt / 2 * k2[0], we + dt / 2 * k2[1], un, zm, okm)
                k4 = deriv(xe + dt * k3[0], we + dt * k3[1], un, z1, ok1)
                xe = xe + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
                we = we + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
                if not bool(torch.isfinite(xe).all()):
                    raise RotorwindError(f"EKF diverged at t = {b.t[n]:.2f} s")
        wall = time.perf_counter() - start
        if env is not None:
            env.warn_if_needed("EKF")
        envelope = dict(env.outside) if env is not None else {}
        ok = b.valid.numpy()
        return [
            WindEstimate(
                "ekf",
                b.t,
                wind[i],
                ok[i],
                diagnostics={
                    "wall_time_s": wall,
                    "batch_size": B,
                    "refreshes": int(refreshes[i]),
                    "innovation_rms": float(np.sqrt(np.mean(innov[i] ** 2))),
                    "envelope_outside": envelope,
                },
                config=asdict(self.cfg),
                extra={"wind_var": pvar[i]},
            )
            for i in range(B)
        ]
