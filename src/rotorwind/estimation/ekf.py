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
0.01 V_f / D for rates) from the last linearisation point, or, where that is larger,
`refresh_noise_floor` sigmas of the state's sensor (3 by default; 0 is the paper's rule, which
on noisy rates refreshes every few samples for nothing).  Eq. (35) is integrated with RK4 at
the log rate; measurements at the half step are linearly interpolated, controls too (or held:
`control_interpolation`, `ekf_model.stage_controls`).
R is the measurement-noise intensity of the continuous filter: sigma^2 dt for samples of
variance sigma^2 every dt (configurable, `measurement_intensity`).  A sample
with a non-finite measurement contributes no innovation: the filter predicts through the gap.

Two solvers give the same discrete solution (the RK4 recursion and its refreshes):
- ``sequential``: the reference, sample by sample: four model calls per sample, and per refresh
  one Jacobian and one Riccati solution (the 5 % test fires every ~5 samples on noisy data);
- ``parallel`` (default): Newton waveform relaxation on a window sliding along the flight.  A
  sweep evaluates f_NN at every RK4 stage point of the window in one batched call (at the
  previous sweep's trajectory), finds where that trajectory refreshes, and updates the gains
  there in one batch (Jacobians in one call; P by one Newton-Kleinman step from the last P at
  that refresh, which the sweeps move only a little).  It then solves the RK4 recursion with f
  linearised about the stored stage points, the A, H of each segment's refresh as Jacobian:
  with the innovation term linear already, every step is affine in the 15-state,
  d_n+1 = Phi_n d_n + c_n, so the only sequential work is a chain of 15 x 15 mat-vecs.  The
  leading samples that no longer change (< `tol`, scaled) and whose refreshes are the ones the
  sweep used, with converged gains, are committed; the window slides on.  At convergence the
  stage points are the stored ones, so the result is the sequential RK4 solution (to `tol`)
  with the same refreshes; the linearisation only sets the sweep count.  Where the sweeps
  stall (deep in a long dropout the prediction can run far from any linearisation) it takes
  sequential steps.  With centred-difference Jacobians the two agree only to ~1e-8: their
  1/h amplifies the solvers' round-off differences in the state.
  The window machinery (`relaxation.WindowRelaxation`) is shared with the scheduled filter;
  `_Relaxation` adds the refreshes and their gains.

Where each piece lives: the linearisation A, H, A_a, Q_a in `ekf_model`; the gain (Riccati,
Newton-Kleinman) in `ekf_gain`; the refresh rule in `ekf_refresh`; the solvers in
`ekf_sequential` and `ekf_parallel`.  This module holds the configuration and the filter.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from .. import config
from ..errors import ConfigError
from ..gcpause import without_gc
from . import ekf_model
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .ekf_gain import kalman_bucy_gain
from .ekf_kernel import RhsKernel
from .ekf_parallel import _Relaxation
from .ekf_refresh import refresh_scales
from .ekf_sequential import _initial_state, sequential
from .ekf_startup import Startup, startup_schedule

__all__ = ["EKFConfig", "KalmanBucyFilter", "kalman_bucy_gain", "_initial_state"]


WIND_MODELS = ("random_walk", "gauss_markov")
JACOBIANS = ("autograd", "central_difference")
INTENSITIES = ("sigma2_dt", "sigma2")
SOLVERS = ("sequential", "parallel")
KERNELS = ("auto", "torch")


@dataclass(frozen=True)
class EKFConfig:
    state_sigma: tuple  # 12 measurement sigmas (R = sigma^2)
    turbulence_sigma: tuple = (0.2, 0.2, 0.2)  # m/s, V of Eq. (33)
    wind_model: str = "random_walk"
    control_interpolation: str = "hold"  # controls between samples: hold | linear (ekf_model)
    wind_process_sigma: float = 2.0  # m/s/sqrt(s): sqrt of the wind-state noise intensity at V_ref
    wind_process_exponent: float = 0.0  # n of q = sigma_w^2 (V / V_ref)^n; 0: the paper
    wind_process_ref_speed: float = 30.0  # m/s, V_ref: the airspeed where q = sigma_w^2
    wind_process_min_speed: float = 10.0  # m/s, V_min: q(V < V_min) = q(V_min)
    gauss_markov_time: float = 10.0  # s, T_w of the first-order Gauss-Markov wind model
    state_process_sigma: tuple = (1e-3,) * 3 + (1e-4,) * 3 + (0.3,) * 3 + (1e-2,) * 3
    refresh_threshold: float = 0.05  # paper: 5 %
    rate_ref_factor: float = 0.01  # rate reference = factor * V_f / D (as the LQR)
    refresh_noise_floor: float = 3.0  # drift below this many sensor sigmas never refreshes
    jacobian: str = "autograd"
    measurement_intensity: str = "sigma2_dt"
    initial_state: str = "measurement"  # measurement | truth (paper: x_e(0) = x(0), if known)
    initial_wind_sigma: float = 0.0  # m/s, prior std of w_e(0) = 0; 0: the paper's steady gain
    solver: str = "parallel"
    window: int = 250  # samples in the sliding window of the parallel solver
    tol: float = 1e-9  # sweep convergence: state change / max(1, |state|), parallel solver
    max_sweeps: int = 4  # sweeps without a committed sample before stepping on sequentially
    kernel: str = "auto"  # f_NN of the parallel solver's sweeps: compiled (ekf_kernel) | torch

    @classmethod
    def from_config(cls, cfg, state_sigma, prefix: str = "estimator.") -> EKFConfig:
        """Validated EKFConfig from the estimator block (sigmas in SI units: m, rad, m/s, rad/s;
        times in s); ConfigError names a bad key."""
        cfg = config.to_plain(cfg)
        wm = config.choice(cfg, "wind_model", WIND_MODELS, prefix)
        return cls(
            state_sigma=tuple(float(s) for s in state_sigma),
            turbulence_sigma=config.vector(cfg, "turbulence_sigma_mps", 3, prefix, lo=0.0),
            wind_model=wm,
            control_interpolation=config.choice(
                cfg, "control_interpolation", ekf_model.CONTROL_INTERPOLATIONS, prefix
            ),
            wind_process_sigma=config.positive(cfg, "wind_process_sigma", prefix),
            wind_process_exponent=config.number(cfg, "wind_process_speed_exponent", prefix, lo=0.0),
            wind_process_ref_speed=config.positive(cfg, "wind_process_ref_speed_mps", prefix),
            wind_process_min_speed=config.positive(cfg, "wind_process_min_speed_mps", prefix),
            gauss_markov_time=config.positive(cfg, "gauss_markov_time_s", prefix),
            state_process_sigma=config.vector(
                cfg, "state_process_sigma", 12, prefix, lo=0.0, strict_lo=True
            ),
            refresh_threshold=config.positive(cfg, "refresh_threshold", prefix),
            rate_ref_factor=config.positive(cfg, "rate_ref_factor", prefix),
            refresh_noise_floor=config.number(cfg, "refresh_noise_floor", prefix, lo=0.0),
            jacobian=config.choice(cfg, "jacobian", JACOBIANS, prefix),
            measurement_intensity=config.choice(cfg, "measurement_intensity", INTENSITIES, prefix),
            initial_state=config.choice(cfg, "initial_state", ("truth", "measurement"), prefix),
            initial_wind_sigma=config.number(cfg, "initial_wind_sigma_mps", prefix, lo=0.0),
            solver=config.choice(cfg, "solver", SOLVERS, prefix),
            window=int(config.number(cfg, "window_samples", prefix, lo=1)),
            tol=config.positive(cfg, "tol", prefix),
            max_sweeps=int(config.number(cfg, "max_sweeps", prefix, lo=1)),
            kernel=config.choice(cfg, "kernel", KERNELS, prefix, EKFConfig.kernel),
        )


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
        self.dt = dt

    # -- linearisation and gain (ekf_model, ekf_gain) -------------------------------------------
    def rhs_kernel(self):
        """The compiled f_NN (`ekf_kernel.RhsKernel`) of the filter's model for the sweeps'
        batched calls, or None: `kernel: torch`, or a model it does not reproduce."""
        if self.cfg.kernel == "torch":
            return None
        return RhsKernel.for_model(self.model)

    def _jacobians(self, x, u, w):
        """A (12,12), H (12,3) of f_NN at one point (1-D tensors)."""
        return ekf_model.jacobians(self.model, self.cfg.jacobian, x, u, w)

    def _jacobians_many(self, x, u, w):
        """A (E,12,12), H (E,12,3) at E points in one model call (`ekf_model.jacobians_many`)."""
        return ekf_model.jacobians_many(self.model, self.cfg.jacobian, x, u, w)

    def gain(self, A: np.ndarray, H: np.ndarray, speed: float):
        """Steady-state K (15, 12) and P (15, 15) of the augmented linear system designed at
        airspeed `speed` [m/s]."""
        Q = self.process_noise(H, speed)
        return kalman_bucy_gain(self.augmented(A, H), self.C, Q, self.R)

    def augmented(self, A: np.ndarray, H: np.ndarray) -> np.ndarray:
        """A_a (..., 15, 15) of the state augmented with the wind, for A (..., 12, 12)."""
        return ekf_model.augmented(A, H, self.wind_decay)

    def design_speed(self, x, w) -> np.ndarray:
        """Airspeed [m/s] (...,) at design states x (..., 12) and winds w (..., 3) for q(V); not
        computed when q does not depend on it (exponent 0, the shipped filter)."""
        if self.cfg.wind_process_exponent == 0:
            return np.full(np.shape(x)[:-1], self.cfg.wind_process_ref_speed)
        return ekf_model.airspeed(x, w)

    def process_noise(self, H: np.ndarray, speed) -> np.ndarray:
        """Q_a (..., 15, 15) = blockdiag(H V H^T + Q_x, q(V) I) for H (..., 12, 3) at the
        design airspeed(s) `speed` (...,) [m/s]."""
        return ekf_model.process_noise(H, self.cfg, speed)

    # -- filter (refresh rule: ekf_refresh; solvers: ekf_sequential, ekf_parallel) ---------------
    def startups(self, x0, u0, n_samples: int, measured: bool) -> list:
        """Per flight, the start-up gains (`ekf_startup`) from the initial design at x0 (B, 12),
        u0 (B, 4) with zero wind (`measured`: x0 is a measurement, not the true state); none
        (the paper's steady gain from t = 0) when initial_wind_sigma is 0."""
        B = len(x0)
        if self.cfg.initial_wind_sigma <= 0:
            return [Startup([], [], 0) for _ in range(B)]
        w0 = torch.zeros(B, 3, dtype=torch.float64)
        A, H = self._jacobians_many(x0, u0, w0)
        speed = self.design_speed(x0, w0)
        Aa, Q = self.augmented(A, H), self.process_noise(H, speed)
        P_inf = np.stack([self.gain(A[e], H[e], speed[e])[1] for e in range(B)])
        P0 = np.zeros((B, 15, 15))
        if measured:  # x_e(0) = a measurement: its variance
            P0[:, :12, :12] = np.diag(self.sigma2)
        P0[:, 12:, 12:] = self.cfg.initial_wind_sigma**2 * np.eye(3)
        return startup_schedule(
            Aa, Q, P_inf, P0, self.C, self.R, self.dt, n_samples, self.cfg.refresh_threshold
        )

    def _scales(self, x0, u0):
        """Reference values of the refresh test's 12 quantities (`ekf_refresh.refresh_scales`)."""
        return refresh_scales(self.model, self.cfg, x0, u0)

    @without_gc
    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        """Wind estimates [m/s, NED] of a batch of flights (Eq. 35, RK4 at the log rate), one
        WindEstimate per flight."""
        start = time.perf_counter()
        env = envelope_counter(self.model)
        self.set_sample_time(b.dt)
        z = hold_last(b.meas, b.valid)
        u = hold_last(b.controls, b.valid)
        scales = self._scales(z[0, 0], u[0, 0])
        with torch.no_grad():
            starts = self.startups(_initial_state(b, z), u[:, 0], b.valid.shape[1], b.x0 is None)
            if self.cfg.solver == "parallel":
                out = _Relaxation(self, b, z, u, scales, starts).run()
            else:
                out = self._sequential(b, z, u, scales, starts)
        wind, pvar, innov, refreshes, info = out
        per = [
            {
                "refreshes": int(refreshes[i]),
                "innovation_rms": float(np.sqrt(np.mean(innov[i] ** 2))),
                "startup_end_s": _startup_end(starts[i], b.t),
                # said in estimate.json so that extra_wind_var is not read as one (README)
                "error_bar": "none: extra_wind_var is the filter's own P, not calibrated",
            }
            for i in range(len(wind))
        ]
        return finish(
            "ekf",
            b,
            wind,
            time.perf_counter() - start,
            env,
            asdict(self.cfg),
            per,
            info,
            [{"wind_var": pvar[i]} for i in range(len(wind))],
        )

    def _sequential(self, b: Batch, z, u, scales, starts):
        """The reference: Eq. (35) sample by sample with RK4 (`ekf_sequential.sequential`)."""
        return sequential(self, b, z, u, scales, starts)


def _startup_end(st: Startup, t) -> float | None:
    """Time [s] of the start-up's steady refresh; None without a start-up or past the log."""
    return float(t[st.end]) if st.active and st.end < len(t) else None
