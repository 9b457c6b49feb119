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
the log rate; measurements at the half step are linearly interpolated, controls held.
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
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import NamedTuple

import numpy as np
import torch
from numpy.lib.stride_tricks import sliding_window_view
from scipy.linalg import solve_continuous_are

from .. import config as C
from ..errors import ConfigError, RotorwindError
from ..gcpause import without_gc
from ..vehicle.linear import batched_jacobian
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .relaxation import WindowRelaxation, _chain, _scaled, linear_rk4

WIND_MODELS = ("random_walk", "gauss_markov")
JACOBIANS = ("autograd", "central_difference")
INTENSITIES = ("sigma2_dt", "sigma2")
SOLVERS = ("sequential", "parallel")


@dataclass(frozen=True)
class EKFConfig:
    state_sigma: tuple  # 12 measurement sigmas (R = sigma^2)
    turbulence_sigma: tuple = (0.2, 0.2, 0.2)  # m/s, V of Eq. (33)
    wind_model: str = "random_walk"
    wind_process_sigma: float = 2.0  # m/s/sqrt(s): sqrt of the wind-state noise intensity
    gauss_markov_time: float = 10.0  # s, T_w of the first-order Gauss-Markov wind model
    state_process_sigma: tuple = (1e-3,) * 3 + (1e-4,) * 3 + (0.3,) * 3 + (1e-2,) * 3
    refresh_threshold: float = 0.05  # paper: 5 %
    rate_ref_factor: float = 0.01  # rate reference = factor * V_f / D (as the LQR)
    refresh_noise_floor: float = 3.0  # drift below this many sensor sigmas never refreshes
    jacobian: str = "autograd"
    measurement_intensity: str = "sigma2_dt"
    initial_state: str = "measurement"  # measurement | truth (paper: x_e(0) = x(0), if known)
    solver: str = "parallel"
    window: int = 1000  # samples in the sliding window of the parallel solver
    tol: float = 1e-11  # sweep convergence: state change / max(1, |state|), parallel solver
    max_sweeps: int = 4  # sweeps without a committed sample before stepping on sequentially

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
        solver = str(C.get(cfg, "solver", prefix))
        if solver not in SOLVERS:
            raise ConfigError(prefix + "solver", f"unknown solver {solver!r}; one of {SOLVERS}")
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
            refresh_noise_floor=C.number(cfg, "refresh_noise_floor", prefix, lo=0.0),
            jacobian=jac,
            measurement_intensity=intensity,
            initial_state=_choice(cfg, "initial_state", ("truth", "measurement"), prefix),
            solver=solver,
            window=int(C.number(cfg, "window_samples", prefix, lo=1)),
            tol=C.positive(cfg, "tol", prefix),
            max_sweeps=int(C.number(cfg, "max_sweeps", prefix, lo=1)),
        )


def _choice(cfg, key, allowed, prefix):
    value = str(C.get(cfg, key, prefix))
    if value not in allowed:
        raise ConfigError(prefix + key, f"unknown {value!r}; one of {allowed}")
    return value


def kalman_bucy_gain(A, C, Q, R):
    """Steady-state gain K = P C^T R^-1 with A P + P A^T - P C^T R^-1 C P + Q = 0 (Eq. 33)."""
    try:
        P = solve_continuous_are(A.T, C.T, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise RotorwindError(f"EKF: Riccati equation has no stabilising solution ({exc})") from exc
    return P @ C.T @ np.linalg.inv(R), P


def _initial_state(b: Batch, z: torch.Tensor) -> torch.Tensor:
    """x_e(0) = x(0) (paper): the log's known initial state when the batch carries one (a
    simulated flight starts from its trim), else the first valid measurement."""
    return b.x0 if b.x0 is not None else z[:, 0]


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

    def _jacobians_many(self, x, u, w):
        """A (E,12,12), H (E,12,3) at E points (x (E,12), u (E,4), w (E,3)) in one model call:
        `_jacobians` with the points along a leading axis (each point's outputs depend on its
        own inputs only, so one backward pass with identity cotangents gives every row)."""
        E = x.shape[0]
        if self.cfg.jacobian == "autograd":
            with torch.enable_grad():
                reps = [v.detach()[:, None].expand(E, 12, v.shape[-1]).clone() for v in (x, u, w)]
                reps[0].requires_grad_(True)
                reps[2].requires_grad_(True)
                y = self.model.rhs(*reps)  # (E, 12 copies, 12)
                eye = torch.eye(12, dtype=y.dtype).expand(E, 12, 12)
                A, H = torch.autograd.grad(y, [reps[0], reps[2]], grad_outputs=eye)
            return A.numpy(), H.numpy()
        z = torch.cat([x, w], -1)  # (E, 15)
        h = 1e-6 * torch.clamp(z.abs(), min=1.0)
        pert = torch.cat([torch.diag_embed(h), -torch.diag_embed(h)], 1)  # (E, 30, 15)
        pts = z[:, None] + pert
        f = self.model.rhs(pts[..., :12], u[:, None].expand(E, 30, 4), pts[..., 12:])
        J = ((f[:, :15] - f[:, 15:]) / (2 * h[..., None])).transpose(1, 2).numpy()
        return J[..., :12], J[..., 12:]

    def gain(self, A: np.ndarray, H: np.ndarray):
        """Steady-state K (15, 12) and P (15, 15) of the augmented linear system."""
        return kalman_bucy_gain(self.augmented(A, H), self.C, self.process_noise(H), self.R)

    def augmented(self, A: np.ndarray, H: np.ndarray) -> np.ndarray:
        """A_a (..., 15, 15) of the state augmented with the wind, for A (..., 12, 12)."""
        Aa = np.zeros((*A.shape[:-2], 15, 15))
        Aa[..., :12, :12], Aa[..., :12, 12:] = A, H
        Aa[..., 12:, 12:] = -self.wind_decay * np.eye(3)
        return Aa

    def process_noise(self, H: np.ndarray) -> np.ndarray:
        """Q_a (..., 15, 15) = blockdiag(H V H^T + Q_x, Q_w) for H (..., 12, 3)."""
        Q = np.zeros((*H.shape[:-2], 15, 15))
        Q[..., :12, :12] = H @ np.diag(np.square(self.cfg.turbulence_sigma)) @ H.swapaxes(-1, -2)
        Q[..., :12, :12] += np.diag(np.square(self.cfg.state_process_sigma))
        Q[..., 12:, 12:] = self.cfg.wind_process_sigma**2 * np.eye(3)
        return Q

    # -- filter --------------------------------------------------------------------------------
    def _scales(self, x0, u0):
        """Reference values of the refresh test's 12 quantities (u, v, w, angles, rates, wind).

        The paper's references (V_f, pi/2, 0.01 V_f / D, V_f) are raised to
        floor * sigma / threshold where the sensor noise is larger: a drift the size of the
        noise is no change of operating point, and refreshing on it (the paper's 5 % of the
        rate reference is ~0.3 of the rate noise) only costs time.
        """
        with torch.no_grad():
            vf = float(self.model.evaluate(x0, u0, torch.zeros(3, dtype=x0.dtype))[2]["Vf"])
        rate = self.cfg.rate_ref_factor * vf / self.model.params.diameter
        paper = np.array([vf] * 3 + [math.pi / 2] * 3 + [rate] * 3 + [vf] * 3)
        sigma = np.concatenate([np.asarray(self.cfg.state_sigma[:9]), np.zeros(3)])
        return np.maximum(paper, self.cfg.refresh_noise_floor * sigma / self.cfg.refresh_threshold)

    @without_gc
    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        start = time.perf_counter()
        env = envelope_counter(self.model)
        self.set_sample_time(b.dt)
        z = hold_last(b.meas, b.valid)
        u = hold_last(b.controls, b.valid)
        scales = self._scales(z[0, 0], u[0, 0])
        with torch.no_grad():
            if self.cfg.solver == "parallel":
                out = _Relaxation(self, b, z, u, scales).run()
            else:
                out = self._sequential(b, z, u, scales)
        wind, pvar, innov, refreshes, info = out
        per = [
            {
                "refreshes": int(refreshes[i]),
                "innovation_rms": float(np.sqrt(np.mean(innov[i] ** 2))),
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

    def _sequential(self, b: Batch, z, u, scales):
        """The reference: Eq. (35) sample by sample with RK4, gains refreshed on the way."""
        B, N = b.valid.shape
        valid = b.valid.to(torch.float64).unsqueeze(-1)
        dt = b.dt
        xe = _initial_state(b, z).clone()  # x_e(0) = x(0)
        we = torch.zeros(B, 3, dtype=torch.float64)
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
        return wind, pvar, innov, refreshes, {"solver": "sequential"}


# -- parallel solver ---------------------------------------------------------------------------
class _Gain:
    """One linearisation: A, H taken at `state` (15,), the gain K (15, 12) and P (15, 15).

    `exact`: P solves its Riccati equation to round-off (else it is one Newton step on the
    way there, good for a sweep but not for a committed sample).  `Mcl` = A_a - K C and
    `KC` = K C (15, 15) make the error system of the linearised recursion; `counts` (3,) and
    `points` are the out-of-box and total network evaluations of its Jacobian.
    """

    def __init__(self, state, Aa, K, P, exact: bool, counts, points: int):
        self.state, self.K, self.P, self.exact = state, K, P, exact
        self.lin = np.concatenate([state[:9], state[12:]])  # the refresh test's reference
        self.pww = np.diagonal(P[12:, 12:]).copy()
        self.KC = np.zeros((15, 15))
        self.KC[:, :12] = K
        self.Mcl = Aa - self.KC
        self.counts, self.points = counts, points


# A Newton-Kleinman correction below this (relative) leaves an error ~10x its square: P exact.
_NK_EXACT = 1e-7


def _newton_kleinman(Aa, Q, P, G):
    """One Newton step on A P + P A^T - P G P + Q = 0 for E problems at once.

    Aa, Q, P (E, 15, 15), G (15, 15).  The correction solves the Lyapunov equation
    A_cl dP + dP A_cl^T = -residual(P), A_cl = A - P G, by an eigendecomposition of A_cl
    (batched; the filter's closed loop is diagonalisable with well-conditioned eigenvectors,
    and an inexact solve only slows the iteration, whose fixed point is the residual's zero).
    Returns (P + dP, its relative size (E,), A_cl stable at the start (E,) bool).
    """
    res = Aa @ P + P @ Aa.swapaxes(-1, -2) - P @ G @ P + Q
    lam, V = np.linalg.eig(Aa - P @ G)
    Vi = np.linalg.inv(V)
    Y = -(Vi @ res @ Vi.swapaxes(-1, -2)) / (lam[..., :, None] + lam[..., None, :])
    dP = (V @ Y @ V.swapaxes(-1, -2)).real
    dP = (dP + dP.swapaxes(-1, -2)) / 2
    P1 = P + dP
    # Relative to the standard deviations: |dP_ij| / sqrt(P_ii P_jj), a covariance's scale
    # (the position variances are 10^4 times the wind's; max |dP| / max |P| would hide the
    # wind block's error).
    sd = np.sqrt(np.abs(np.diagonal(P1, axis1=-2, axis2=-1)))
    rel = (np.abs(dP) / (sd[..., :, None] * sd[..., None, :])).max((-1, -2))
    return P1, rel, lam.real.max(-1) < 0


def _rk4_error_step(d, Mcl, KC, gap, dt, rho=None):
    """One RK4 step of the linear error system e' = (Mcl + gap_k KC) e.

    Mcl = A_a - K C is the closed loop; gap (..., 4) is 1 at stages without innovation
    (dropouts), or None if there are none.  d (..., 15, m) start deviations (m columns);
    Mcl, KC (..., 15, 15); rho (..., 4, 15): residuals added to stages 2-4 and to the end
    point (None: zero).  Returns the stage deviations (..., 4, 15, m) and the end one (..., 15, m).
    """

    def slope(k, v):
        out = Mcl @ v
        return out if gap is None else out + gap[..., k, None, None] * (KC @ v)

    rows = None if rho is None else [rho[..., k, :, None] for k in range(4)]
    return linear_rk4(d, slope, rows, dt, -3)


def _refresh_nodes(pts, lin, scales, threshold, band: int = 16):
    """Indices into pts (M, 12) where the sequential test refreshes, starting from lin (12,).

    The test is the sequential filter's, max |pt - lin| / scales > threshold, with lin reset
    to the point at each refresh.  Refreshes come every few samples: the test of every point
    against the next `band` ones is one vectorised step, and the chain of refreshes then
    only follows those offsets (scanning on where a gap is longer than the band)."""
    M = len(pts)
    ahead = sliding_window_view(np.concatenate([pts[1:], np.full((band, 12), np.nan)]), band, 0)
    over = np.max(np.abs(ahead.swapaxes(1, 2) - pts[:, None]) / scales, -1) > threshold
    step = np.where(over.any(1), over.argmax(1) + 1, 0)  # (M,) offset of the next, 0: > band
    events, k = [], _scan(pts, 0, lin, scales, threshold)
    while k < M:
        events.append(k)
        k = k + step[k] if step[k] else _scan(pts, k + 1 + band, pts[k], scales, threshold)
    return events


def _scan(pts, start, lin, scales, threshold, chunk: int = 32):
    """First index >= start where pts refreshes against lin (len(pts) if none)."""
    while start < len(pts):
        block = np.max(np.abs(pts[start : start + chunk] - lin) / scales, axis=1) > threshold
        if block.any():
            return start + int(block.argmax())
        start += chunk
    return len(pts)


class _Plan(NamedTuple):
    """A sweep's gains: the refreshes it found (window nodes per flight), the gains in force
    (per flight, segment 0 = the front's), and the error system of each step."""

    events: list
    gains: list
    Mcl_all: np.ndarray  # (S, 15, 15) over all flights' segments
    KC_all: np.ndarray
    gseg: np.ndarray  # (B, W) each step's segment, into Mcl_all
    Mcl: np.ndarray  # (B, W, 15, 15) each step's
    KC: np.ndarray


class _Relaxation(WindowRelaxation):
    """The window relaxation (`relaxation.WindowRelaxation`) with the gains refreshed where the
    trajectory of the sweep refreshes; their refreshes and gains must agree with the final
    trajectory's before a sample is committed."""

    def __init__(self, flt: KalmanBucyFilter, b: Batch, z, u, scales):
        B, N = b.valid.shape
        s0 = np.concatenate([_initial_state(b, z).numpy(), np.zeros((B, 3))], 1)
        super().__init__(flt, b, z, u, s0)
        self.scales = scales
        self.G_R = flt.C.T @ np.linalg.inv(flt.R) @ flt.C  # C^T R^-1 C of the Riccati equation
        self.cache = [{} for _ in range(B)]  # absolute sample -> _Gain of a refresh there
        self.wind = np.zeros((B, N, 3))
        self.pvar = np.zeros((B, N, 3))
        self.innov = np.zeros((B, N))
        self.refreshes = np.zeros(B, dtype=int)
        self.newton_steps = self.riccati_solves = 0
        # The initial design (not a refresh)
        self.gain = [self._exact_gain(s, c) for s, c in zip(s0, self.u[:, 0], strict=True)]
        for i, g in enumerate(self.gain):
            self.tap.add(g.counts, g.points)
            self.pvar[i, 0] = g.pww

    # -- gains ---------------------------------------------------------------------------------
    def _gains(self, states, controls, warm=None, exact=False):
        """_Gain at E points (states (E, 15), controls (E, 4)), None where there is none.

        Jacobians in one batched call.  P by Newton-Kleinman steps from warm (E, 15, 15):
        the sweeps move a refresh point a little each time, so its last P is a close start
        and one step per sweep keeps up with it.  With `exact` (or no warm start) the steps
        go on to convergence and the Riccati solver takes the rest.  An unconverged guess
        can be far off (non-finite Jacobian, no stabilising start): its gain is None."""
        flt = self.flt
        x = torch.from_numpy(np.ascontiguousarray(states[:, :12]))
        w = torch.from_numpy(np.ascontiguousarray(states[:, 12:]))
        u = torch.from_numpy(np.ascontiguousarray(controls))
        (A, H), masks = self.tap.call(flt._jacobians_many, x, u, w)
        Aa, Q = flt.augmented(A, H), flt.process_noise(H)
        E = len(states)
        P = np.zeros((E, 15, 15))
        ok = np.isfinite(Aa).all((-1, -2))
        done = np.zeros(E, dtype=bool)  # P converged
        if warm is None:
            ok[:] = False
        else:
            P[:] = warm
            for _ in range(4 if exact else 1):
                rows = np.flatnonzero(ok & ~done)
                if not rows.size:
                    break
                try:
                    P[rows], rel, stable = _newton_kleinman(Aa[rows], Q[rows], P[rows], self.G_R)
                except np.linalg.LinAlgError:  # an eigensolver failure: leave it to the solver
                    rel, stable = np.full(len(rows), np.inf), np.zeros(len(rows), dtype=bool)
                ok[rows] = stable & np.isfinite(rel) & (rel < 0.5)
                done[rows] = ok[rows] & (rel < _NK_EXACT)
                self.newton_steps += int(ok[rows].sum())
        K = P @ flt.C.T @ np.linalg.inv(flt.R)
        per = 12 if self.cfg.jacobian == "autograd" else 30
        out = []
        for e in range(E):
            if (exact or warm is None) and not done[e] and np.isfinite(Aa[e]).all():
                try:
                    K[e], P[e] = flt.gain(A[e], H[e])
                except RotorwindError:
                    out.append(None)
                    continue
                self.riccati_solves += 1
                ok[e] = done[e] = True
            if not ok[e]:
                out.append(None)
                continue
            counts = masks[e].sum(0) if masks is not None else np.zeros(3)
            out.append(_Gain(states[e].copy(), Aa[e], K[e], P[e], done[e], counts, per))
        return out

    def _exact_gain(self, state, control, warm=None):
        """The converged gain at one point (warm P (15, 15): a start for Newton's method)."""
        (g,) = self._gains(state[None], control[None], None if warm is None else warm[None], True)
        if g is None:
            raise RotorwindError(
                "EKF: no stabilising Riccati solution (or a non-finite Jacobian) at the "
                f"estimate {np.array2string(state, precision=3)}"
            )
        return g

    def _events(self, i, G, last=None):
        """Window nodes 1 .. last (default: the flight's remaining ones) that refresh."""
        n_eff = min(self.W, self.N - 1 - self.front[i]) if last is None else last
        pts = np.concatenate([G[1 : n_eff + 1, :9], G[1 : n_eff + 1, 12:]], 1)
        ev = _refresh_nodes(pts, self.gain[i].lin, self.scales, self.cfg.refresh_threshold)
        return [e + 1 for e in ev]

    def _fresh(self, g, state, slack=1.0):
        """Whether gain g (or None) was taken at `state`, to slack * tol."""
        return g is not None and _scaled(g.state - state, state).max() <= slack * self.cfg.tol

    def _segment_gains(self):
        """Refreshes of the current trajectory and the gain in force at each window step.

        Returns (events per flight, gains per flight (segment 0 = the front's), segment of
        each step (B, W)).  The gain of every refresh whose point moved, or whose P is not
        converged yet, gets one Newton-Kleinman step at the new point (all in one batch);
        the first one starts from the previous refresh's P.  At nodes not swept yet (a raw
        guess, whose refreshes are mostly noise) or where the step fails, the last gain
        stands in; such a refresh is not committed before its gain is settled."""
        events, need = [], []
        for i in range(self.B):
            ev = self._events(i, self.G[i])
            events.append(ev)
            warm = self.gain[i].P
            for e in ev:
                a, state = self.front[i] + e, self.G[i, e]
                g = self.cache[i].get(a)
                settled = self._fresh(g, state) and g.exact
                if not settled and np.isfinite(self.chg[i, e]):
                    need.append((i, a, state, warm if g is None else g.P))
                warm = warm if g is None else g.P
        if need:
            states = np.stack([n[2] for n in need])
            controls = np.stack([self.u[i, a] for i, a, _, _ in need])
            warm = np.stack([n[3] for n in need])
            new = self._gains(states, controls, warm)
            for (i, a, _, _), g in zip(need, new, strict=True):
                if g is not None:
                    self.cache[i][a] = g
        gains, seg = [], np.zeros((self.B, self.W), dtype=int)
        for i, ev in enumerate(events):
            row = [self.gain[i]]
            for e in ev:
                g = self.cache[i].get(self.front[i] + e)
                row.append(g if g is not None else row[-1])
            gains.append(row)
            seg[i] = np.searchsorted(np.asarray(ev, dtype=int), np.arange(self.W), side="right")
        return events, gains, seg

    # -- the sweep's linearisation -------------------------------------------------------------
    def _linearise(self):
        """The gain of each step from the refreshes of the current trajectory (the settled
        ones, or a Newton step on the way there), and each step's error system."""
        events, gains, seg = self._segment_gains()
        flat = [g for row in gains for g in row]
        gseg = seg + np.cumsum([0] + [len(r) for r in gains[:-1]])[:, None]  # into flat
        Mcl_all = np.stack([g.Mcl for g in flat])
        KC_all = np.stack([g.KC for g in flat])
        Mcl, KC = Mcl_all[gseg], KC_all[gseg]
        return KC[..., :12], _Plan(events, gains, Mcl_all, KC_all, gseg, Mcl, KC)

    def _transition(self, Mcl_all, KC_all, gseg, oks):
        """Phi (B, W, 15, 15) of each step, computed once per (segment, dropout pattern)."""
        ok0, ok1 = oks[..., 0].astype(int), oks[..., 3].astype(int)
        code = gseg * 4 + 2 * ok0 + ok1
        uniq, inv = np.unique(code, return_inverse=True)
        s, p0, p1 = uniq // 4, (uniq // 2) % 2, uniq % 2
        okp = np.stack([p0, p0 * p1, p0 * p1, p1], -1)
        gap = None if okp.all() else 1.0 - okp
        eye = np.broadcast_to(np.eye(15), (len(uniq), 15, 15))
        _, Phi = _rk4_error_step(eye, Mcl_all[s], KC_all[s], gap, self.dt)
        return Phi[inv.reshape(code.shape)]

    def _solve(self, plan, oks, rho):
        """The linearised recursion's deviations from the stored points: d_n+1 = Phi_n d_n +
        c_n from d_0 = 0 (the committed state), c_n the step from d_n = 0."""
        B, W, dt = self.B, self.W, self.dt
        gap = None if oks.all() else 1.0 - oks
        Phi = self._transition(plan.Mcl_all, plan.KC_all, plan.gseg, oks)
        _, c = _rk4_error_step(np.zeros((B, W, 15, 1)), plan.Mcl, plan.KC, gap, dt, rho)
        d = _chain(Phi, c[..., 0])
        dst, _ = _rk4_error_step(d[:, :-1, :, None], plan.Mcl, plan.KC, gap, dt, rho)
        return d, dst[..., 0]  # (B, W + 1, 15), (B, W, 4, 15)

    # -- commit --------------------------------------------------------------------------------
    def _settle(self, i, c, plan):
        """Shorten a converged prefix of c steps to what the sweep's refreshes support.

        The refreshes of the updated trajectory must be those the sweep used (plan: its
        window nodes and gains, gains[0] the front's), each with a settled gain taken at
        its refresh point.  At the first one that differs the prefix stops (the steps before
        it do not depend on it); a refresh there gets its gain when committed.  Returns
        (c, [(window node, gain or None to take)] of the refreshes in the prefix)."""
        gains = plan.gains[i]
        old = [e for e in plan.events[i] if e <= c]
        new = self._events(i, self.G[i], last=c)
        chosen = []
        for j in range(max(len(old), len(new))):
            e_old = old[j] if j < len(old) else None
            e_new = new[j] if j < len(new) else None
            if e_old != e_new:  # a refresh moved, appeared or went
                c = min(e for e in (e_old, e_new) if e is not None)
                if e_new == c:
                    chosen.append((c, None))
                break
            g = gains[j + 1]
            # Taken at the point before the sweep, which moved < tol since.
            if self.cache[i].get(self.front[i] + e_new) is not g or not (
                g.exact and self._fresh(g, self.G[i, e_new], slack=2.0)
            ):
                c = e_new
                chosen.append((c, None))
                break
            chosen.append((e_new, g))
        return c, chosen

    def _record(self, i, c, refreshes):
        """Outputs of samples front+1 .. front+c; refreshes [(window node, gain or None)]."""
        f0 = self.front[i]
        G = self.G[i, 1 : c + 1]
        rows = slice(f0 + 1, f0 + c + 1)
        self.wind[i, rows] = G[:, 12:]
        e = (self.z[i, rows] - G[:, :12]) * self.ok[i, rows, None]
        self.innov[i, rows] = np.sqrt((e * e).sum(-1))
        # pvar of sample n comes from the gain in force before n's own refresh (step n - 1).
        gain, lo = self.gain[i], 0
        for e, g in refreshes:
            self.pvar[i, f0 + lo + 1 : f0 + e + 1] = gain.pww
            if g is None:  # a refresh the sweep did not foresee or settle, at the commit point
                cached = self.cache[i].get(f0 + e)
                warm = gain.P if cached is None else cached.P
                g = self._exact_gain(self.G[i, e], self.u[i, f0 + e], warm)
            self.tap.add(g.counts, g.points)
            gain, lo = g, e
        self.pvar[i, f0 + lo + 1 : f0 + c + 1] = gain.pww
        self.refreshes[i] += len(refreshes)
        self.gain[i] = gain
        self.cache[i] = {a: g for a, g in self.cache[i].items() if a > f0 + c}

    def _steps(self, i, m, rhs):
        """m steps of flight i by the sequential recursion itself (RK4 from the front, one
        model call per stage, the refresh test at every node); returns their refreshes."""
        flt, dt, f0 = self.flt, self.dt, self.front[i]
        s, gain, refreshes = self.G[i, 0].copy(), self.gain[i], []

        def slope(v, a, z, ok):
            """Eq. (35) at v (15,) with controls u_a, measurement z and its weight ok."""
            vt = torch.from_numpy(v)
            f = rhs(vt[:12], torch.from_numpy(self.u[i, a]), vt[12:])
            out = gain.K @ ((z - v[:12]) * ok)
            out[:12] += f.numpy()
            out[12:] -= flt.wind_decay * v[12:]
            return out

        for n in range(m):
            a = f0 + n
            z0, z1, ok0, ok1 = self.z[i, a], self.z[i, a + 1], self.ok[i, a], self.ok[i, a + 1]
            zm, okm = (z0 + z1) / 2, ok0 * ok1
            k1 = slope(s, a, z0, ok0)
            k2 = slope(s + dt / 2 * k1, a, zm, okm)
            k3 = slope(s + dt / 2 * k2, a, zm, okm)
            k4 = slope(s + dt * k3, a, z1, ok1)
            s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if not np.isfinite(s).all():
                raise RotorwindError(f"EKF diverged at t = {self.t[a]:.2f} s")
            self.G[i, n + 1] = s
            lin = np.concatenate([s[:9], s[12:]])
            if np.max(np.abs(lin - gain.lin) / self.scales) > self.cfg.refresh_threshold:
                gain = self._exact_gain(s, self.u[i, a + 1], gain.P)
                refreshes.append((n + 1, gain))
        return refreshes

    def run(self):
        """(wind, pvar, innov, refreshes, info), as `KalmanBucyFilter._sequential`."""
        super().run()
        info = self.info(gain_newton_steps=self.newton_steps, riccati_solves=self.riccati_solves)
        return self.wind, self.pvar, self.innov, self.refreshes, info
