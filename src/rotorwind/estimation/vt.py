"""The variational technique (paper Eqs. 18-28, MODELING.md s.9).

Co-state pair, discretised at the log rate (sample n, step dt):

    G_n     = (dg/dw)^T R^-1 (z_n - g_NN(x_n, u_n, w_n))     one reverse-mode VJP (autograd)
    lam_n+1 = rho lam_n + beta G_n
    w_n+1   = w_n + dt a_MAX tanh(|lam_n+1|) lam_n+1 / |lam_n+1|

with the co-state form selecting (rho, beta):

- ``literal``   rho = 1, beta = dt: lam' = G, the pair as printed (an undamped oscillator);
- ``leaky``     rho = exp(-dt / tau), beta = dt: lam' = G - lam / tau (damped co-state);
- ``algebraic`` rho = 0, beta = c: lam = c G, the instantaneous gradient (a saturated descent).

The update of lam before w is the symplectic (semi-implicit) Euler scheme: it neither adds nor
removes energy from the literal oscillator, so the comparison of the forms is not coloured by
the integrator.  One g evaluation and one VJP per sample (the parallel solver forms G from
the three autograd rows of J on the sweeps that take J anyway).  A sample with any non-finite input
(a dropout) freezes both lam and w: the estimate is held through the gap.

Two solvers give the same discrete solution:
- ``sequential``: the recursion above, one batched model call per sample;
- ``parallel`` (default): Newton waveform relaxation on a window sliding along the flight.
  Each sweep evaluates g and the VJP for the whole window in one batched call at the previous
  sweep's trajectory, then runs the cheap 3-D recursion with G linearised around it,
  G(w) ~ G(w_bar) - J^T R^-1 J (w - w_bar), J taken when a sample enters the window and
  once more at its first swept trajectory (near-Newton: the window converges as a whole);
  the converged leading samples are committed and the window slides on.  At
  convergence w == w_bar, so the result is the sequential solution (to `tol`), not an
  approximation of it; the linearisation only decides how fast the sweeps converge.
"""

from __future__ import annotations

import math
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass

import numpy as np
import torch

from .. import config
from ..errors import ConfigError, RotorwindError
from ..gcpause import without_gc
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .nn_model import wind_jacobian, with_float32_networks
from .vt_kernel import NetworkKernel, add_counts, held_time_major, recursion_one, same_flights

COSTATES = ("literal", "leaky", "algebraic")
# Sweeps after which a window sample's linearisation is taken afresh at its trajectory (the
# parallel solver; speed only).  Measured on case 3 (50 s, 5001 samples, window over the
# flight, tol 1e-11): () 14 sweeps (13.5 evaluations a sample), (1,) 7 sweeps (7.0 evaluations, 1.0
# linearisation a sample), (1, 2) 7 sweeps (2.0 linearisations); with an 800-sample window
# 85 / 50 / 47 sweeps; the old solver (J at entry only, 800 samples) 61 sweeps.
RELINEARISE_AT = (1,)
# Flight-samples per chunk of the zero-wind metric pass (speed only; results are per sample).
# One forward and three reverse passes over 100,100 samples (case 3, 10 s x 100 copies) in
# one process: 2.9-3.4 s in one chunk, 2.1 s in chunks of 20,020, 1.8-2.7 s of 5,005, 2.5-3.5 s
# of 2,002 (load ~6): large chunks fall out of cache, small ones pay the per-op cost.
METRIC_CHUNK = 20_000
METRICS = ("gradient", "gauss_newton")
SOLVERS = ("sequential", "parallel", "auto")
MISSING_TRUE_STATE = ("measured", "error")
BATCH_NETWORK_DTYPES = ("float64", "float32")
KERNELS = ("auto", "torch")
# every key of an estimator block the VT reads (`defaults`: a Hydra config file read raw)
CONFIG_KEYS = (
    "name", "defaults", "a_max_mps2", "accel_sigma_mps2", "costate", "leak_time_s",
    "algebraic_gain", "solver", "auto_batch", "window_samples", "tol_mps", "use_true_state",
    "missing_true_state", "metric", "gauss_newton_gain", "batch_network_dtype", "kernel",
    "kernel_threads",
)  # fmt: skip


@dataclass(frozen=True)
class VTConfig:
    a_max: float = 1.0  # m/s^2, paper
    accel_sigma: float = 0.05  # m/s^2, paper; R = sigma^2 I
    costate: str = "leaky"
    leak_time: float = 0.2  # s, leaky co-state time constant
    algebraic_gain: float = 0.01  # (m s)/(m/s^2)..., lam = c G for the algebraic form
    solver: str = "auto"
    auto_batch: int = 8  # "auto": parallel below this many flights, sequential from it
    window: int = 5001  # samples in the parallel solver's sliding window (conf: window_samples)
    tol: float = 1e-11  # m/s, sweep convergence on w
    use_true_state: bool = True  # paper: all states observable exactly for the VT
    missing_true_state: str = "measured"  # log without truth: "measured" (logged) | "error"
    metric: str = "gauss_newton"  # gradient (paper) | gauss_newton (co-state driven by K^-1 G)
    gauss_newton_gain: float = 20.0  # 1/(m s), kappa in lam' = kappa K^-1 G; assumed
    batch_network_dtype: str = "float64"  # the sequential (batched) solver's networks
    kernel: str = "auto"  # the model of both solvers: compiled (vt_kernel) where it can be
    kernel_threads: int = 1  # threads of the compiled batched solver (flights split evenly)

    @classmethod
    def from_config(cls, cfg, prefix: str = "estimator.") -> VTConfig:
        """Validated VTConfig from the estimator block (a_MAX [m/s^2], times [s]); ConfigError names
        a bad key."""
        cfg = config.to_plain(cfg)
        config.no_unknown(cfg, CONFIG_KEYS, prefix)
        costate = config.choice(cfg, "costate", COSTATES, prefix)
        solver = config.choice(cfg, "solver", SOLVERS, prefix)
        metric = config.choice(cfg, "metric", METRICS, prefix, default=cls.metric)
        return cls(
            metric=metric,
            gauss_newton_gain=config.positive(cfg, "gauss_newton_gain", prefix)
            if "gauss_newton_gain" in cfg
            else cls.gauss_newton_gain,
            a_max=config.positive(cfg, "a_max_mps2", prefix),
            accel_sigma=config.positive(cfg, "accel_sigma_mps2", prefix),
            costate=costate,
            leak_time=config.positive(cfg, "leak_time_s", prefix),
            algebraic_gain=config.positive(cfg, "algebraic_gain", prefix),
            solver=solver,
            auto_batch=int(config.number(cfg, "auto_batch", prefix, lo=1))
            if "auto_batch" in cfg
            else cls.auto_batch,
            window=int(config.number(cfg, "window_samples", prefix, lo=1)),
            tol=config.positive(cfg, "tol_mps", prefix),
            use_true_state=bool(config.get(cfg, "use_true_state", prefix)),
            # what the VT does on a log without the true state it is set to read
            missing_true_state=config.choice(
                cfg, "missing_true_state", MISSING_TRUE_STATE, prefix, cls.missing_true_state
            ),
            # the networks' float type in the sequential (batched) solver
            batch_network_dtype=config.choice(
                cfg,
                "batch_network_dtype",
                BATCH_NETWORK_DTYPES,
                prefix,
                VTConfig.batch_network_dtype,
            ),
            # auto: the compiled model (`vt_kernel`) where it reproduces the network model, in
            # both solvers
            kernel=config.choice(cfg, "kernel", KERNELS, prefix, VTConfig.kernel),
            kernel_threads=_threads(cfg, prefix) if "kernel_threads" in cfg else cls.kernel_threads,
        )

    def recursion(self, dt: float) -> tuple[float, float]:
        """(rho, beta) of lam_n+1 = rho lam_n + beta G_n for the chosen co-state form."""
        if self.costate == "literal":
            return 1.0, dt
        if self.costate == "leaky":
            return math.exp(-dt / self.leak_time), dt
        return 0.0, self.algebraic_gain


def _same_flights(v) -> bool:
    """Whether every flight of a (B, N, m) batch (tensor or array) has exactly the first one's
    values."""
    return bool((v == v[:1]).all())


def _shared_view(v: torch.Tensor) -> bool:
    """Whether a (B, N, m) batch tensor is one flight's array expanded over B > 1 flights."""
    return v.shape[0] > 1 and v.stride(0) == 0


def _threads(cfg, prefix: str) -> int:
    """The kernel_threads key: a whole number >= 1 (ConfigError naming it otherwise)."""
    n = config.number(cfg, "kernel_threads", prefix, lo=1)
    if n != int(n):
        raise ConfigError(f"{prefix}kernel_threads", f"expected a whole number, got {n}")
    return int(n)


def _copies(v: torch.Tensor) -> bool:
    """Whether every flight of a (B, N, m) batch tensor has the first one's values."""
    return _shared_view(v) or same_flights(np.ascontiguousarray(v.detach().numpy()))


def _in_groups(run, B: int, threads: int) -> list:
    """run(lo, hi) on min(threads, B) groups of the B flights at once (the compiled loops
    release the GIL; each call its own inputs and scratch), in order."""
    threads = min(threads, B)
    if threads == 1:
        return [run(0, B)]
    bounds = np.linspace(0, B, threads + 1).astype(int)
    with ThreadPoolExecutor(threads) as pool:
        return list(pool.map(run, bounds[:-1], bounds[1:]))


def _accel_dir(lam: np.ndarray, a_max: float) -> np.ndarray:
    """a_MAX tanh(|lam|) lam / |lam| (zero at lam = 0), for (B, 3) arrays."""
    n = np.sqrt((lam * lam).sum(-1, keepdims=True))
    scale = np.where(n > 0, a_max * np.tanh(n) / np.where(n > 0, n, 1.0), 0.0)
    return scale * lam


def _recursion_one(G, M, w_bar, ok, lam, w, rho, beta, dt, a_max):
    """`VariationalEstimator._recursion` for a single flight, compiled
    (`vt_kernel.recursion_one`; the same arithmetic on scalars, without numpy's ~1 us per
    call on 3-vectors; the batched-vs-single test checks the two paths against each other).
    The linearised forcing beta (G + M (w - w_bar)) is c + B w with c = beta (G - M w_bar) and
    B = beta M, formed for the window at once."""
    n = len(G)
    c = beta * (G - np.einsum("nij,nj->ni", M, w_bar))
    traj, lams, w_end = np.empty((1, n, 3)), np.empty((1, n, 3)), np.empty((1, 3))
    recursion_one(
        c, np.ascontiguousarray(beta * M), np.ascontiguousarray(ok, dtype=np.bool_),
        np.ascontiguousarray(lam, dtype=float), np.ascontiguousarray(w, dtype=float),
        float(rho), float(dt * a_max),
        traj[0], lams[0], w_end[0],
    )  # fmt: skip
    return traj, lams, w_end


class _Window:
    """The parallel solver's sliding window: trajectory w_bar (B, L, 3), linearisation
    M (B, L, 3, 3) and age (L,) (sweeps each sample has been through) of the L samples from
    the first uncommitted one.  Samples enter at the tail, so ages never increase along it."""

    def __init__(self, B: int):
        self.w_bar = np.zeros((B, 0, 3))
        self.M = np.zeros((B, 0, 3, 3))
        self.age = np.zeros(0, dtype=int)

    @property
    def length(self) -> int:
        return self.w_bar.shape[1]

    def extend(self, w_bar, M):
        self.w_bar = np.concatenate([self.w_bar, w_bar], 1)
        self.M = np.concatenate([self.M, M], 1)
        self.age = np.concatenate([self.age, np.zeros(w_bar.shape[1], dtype=int)])

    def drop(self, k: int):
        self.w_bar, self.M, self.age = self.w_bar[:, k:], self.M[:, k:], self.age[k:]

    def relinearised(self, age: int) -> tuple[int, int]:
        """[i0, i1): the window samples of this age (contiguous, ages fall along the window)."""
        i0 = int(np.searchsorted(-self.age, -age, side="left"))
        return i0, int(np.searchsorted(-self.age, -age, side="right"))


class VariationalEstimator:
    """VT wind estimator over a network (or analytic) vehicle model."""

    name = "vt"

    def __init__(self, model, cfg: VTConfig):
        self.model, self.cfg = model, cfg
        self.r_inv = 1.0 / cfg.accel_sigma**2

    # -- model pieces ------------------------------------------------------------------------
    def _gradient(self, x, u, z, w, need_jacobian: bool, model=None):
        """G = J^T R^-1 (z - g) at (x, u, w) for (..., 3) w; optionally M = -J^T R^-1 J.

        G is one reverse-mode VJP; where J is wanted anyway (its three rows are three reverse
        passes), G is J^T R^-1 r from those rows instead of a fourth pass: the same autograd
        derivatives, summed in another order (~1e-16 relative)."""
        kernel = self._kernel(model)
        if kernel is not None:  # g and J from the compiled model: J comes with every call
            g, J = self._kernel_jacobian(kernel, x, u, w)
            resid = z - g
            if not need_jacobian:
                G = (J.transpose(-1, -2) @ (self.r_inv * resid).unsqueeze(-1)).squeeze(-1)
                return G, None, resid
            return self._from_jacobian(J, resid)
        w = w.detach().requires_grad_(True)
        g = (model or self.model).specific_force(x, u, w)
        resid = (z - g).detach()
        if not need_jacobian:
            (G,) = torch.autograd.grad(g, w, grad_outputs=self.r_inv * resid)
            return G.detach(), None, resid
        rows = [torch.autograd.grad(g[..., i].sum(), w, retain_graph=i < 2)[0] for i in range(3)]
        J = torch.stack(rows, -2)  # (..., 3 outputs, 3 wind)
        return self._from_jacobian(J, resid)

    def _kernel_jacobian(self, kernel, x, u, w):
        """(g, J) at (..., 12) x, (..., 4) u, (..., 3) w through the compiled model, as torch
        tensors of the inputs' leading shape; the model's out-of-box counter updated."""
        lead = x.shape[:-1]
        g, J, counts = kernel.jacobian(*(v.detach().numpy() for v in (x, u, w)))
        add_counts(getattr(self.model.loads, "envelope", None), g.shape[0], counts)
        return torch.from_numpy(g).reshape(*lead, 3), torch.from_numpy(J).reshape(*lead, 3, 3)

    def _from_jacobian(self, J, resid):
        """(G = J^T R^-1 r, M = -J^T R^-1 J, r) from J (..., 3, 3) and the residual r."""
        Jt = J.transpose(-1, -2)
        G = (Jt @ (self.r_inv * resid).unsqueeze(-1)).squeeze(-1)
        return G, -self.r_inv * Jt @ J, resid

    def _preconditioner(self, x, u, z=None, model=None):
        """(K0^-1 for the gauss_newton metric, M0 = -K0) with K0 = J0^T R^-1 J0, J0 = dg/dw at
        zero wind: a function of the data alone, so both solvers use the same metric (None,
        None: the gradient metric, which needs neither).  With z, also G0 and r0 at zero wind
        (`_from_jacobian`): the parallel solver's first sweep starts there."""
        if self.cfg.metric != "gauss_newton":
            return (None, None) if z is None else (None, None, None, None)
        w0 = torch.zeros(*x.shape[:-1], 3, dtype=x.dtype)
        kernel = self._kernel(model)
        if kernel is not None:
            g, J = self._kernel_jacobian(kernel, x, u, w0)
        else:
            g, J = wind_jacobian(model or self.model, x, u, w0)
        K0 = self.r_inv * J.transpose(-1, -2) @ J
        out = (torch.linalg.inv(K0), -K0)
        if z is None:
            return out
        G0, _, r0 = self._from_jacobian(J, (z - g).detach())
        return (*out, G0, r0)

    def _preconditioner_chunked(self, x, u, z=None, samples: int = METRIC_CHUNK, model=None):
        """`_preconditioner` over (B, N) inputs in equal chunks of time of <= `samples`
        flight-samples (for memory, and for speed: `METRIC_CHUNK`)."""
        if self.cfg.metric != "gauss_newton":
            return (None, None) if z is None else (None, None, None, None)
        B, N = x.shape[:2]
        if z is None and B > 1 and _same_flights(x) and _same_flights(u):
            # Noisy copies of one flight read through its true state (the batched bench, a
            # sensor-noise ensemble): the metric is data-only, so one flight's serves all.
            one = self._preconditioner_chunked(x[:1], u[:1], None, samples, model)
            return tuple(t.expand(B, *t.shape[1:]) for t in one)
        chunks = max(1, -(-B * N // samples))  # ceil: no short tail chunk of its own
        step = max(1, -(-N // chunks))
        parts = [
            self._preconditioner(
                x[:, i : i + step],
                u[:, i : i + step],
                None if z is None else z[:, i : i + step],
                model,
            )
            for i in range(0, x.shape[1], step)
        ]
        return tuple(torch.cat(p, 1) for p in zip(*parts, strict=True))

    def _forcing(self, x, u, z, w, P, need_jacobian: bool):
        """The co-state's forcing F and its linearisation dF/dw (None unless asked).

        gradient:     F = G = J^T R^-1 r (one VJP), dF/dw ~ M = -J^T R^-1 J;
        gauss_newton: F = kappa K0^-1 G, kappa times the wind error that explains the
                      residual, dF/dw ~ kappa K0^-1 M (= -kappa I where J = J0).  Every
                      direction of the wind then converges at one rate; the gradient form
                      moves each direction at a speed proportional to its information, which
                      drags u_g along in a w_g step.
        The linearisation only sets how fast the parallel solver's sweeps converge: with J at
        the trajectory where a sample enters the window instead of J0 they take ~35 % fewer
        (measured on case 3), which pays for the three extra reverse passes on those samples.
        """
        G, M, r = self._gradient(x, u, z, w, need_jacobian)
        if P is None:
            return G.numpy(), None if M is None else M.numpy(), r
        F = self.cfg.gauss_newton_gain * (P @ G.unsqueeze(-1)).squeeze(-1)
        return F.numpy(), None if M is None else self._metric_linear(P, M), r

    def _batch_model(self):
        """The model of the sequential (batched) solver: `batch_network_dtype` float32 gives
        its networks in float32 (`nn_model.with_float32_networks`), else the model itself."""
        if self.cfg.batch_network_dtype == "float32":
            if getattr(self, "_float32_model", None) is None:
                self._float32_model = with_float32_networks(self.model)
            return self._float32_model
        return self.model

    def _step_forcing(self, x, u, z, w, Ps, n, model):
        """The sequential loop's forcing at step n for (B, m) inputs and (B, 3) numpy w:
        `_forcing` with kappa K0^-1 G as three products and a sum, not a (B, 3, 3) batched
        matmul (~0.35 ms a step at 1000 flights, as much as ~30 elementwise ops)."""
        G, _, r = self._gradient(x, u, z, torch.from_numpy(w), False, model)
        if Ps is None:
            return G.numpy(), r
        F = self.cfg.gauss_newton_gain * (Ps[n] * G.unsqueeze(-2)).sum(-1)
        return F.numpy(), r

    def _metric_linear(self, P, M):
        """dF/dw of the gauss_newton forcing from M = -J^T R^-1 J: kappa K0^-1 M (numpy)."""
        return (self.cfg.gauss_newton_gain * (P @ M)).numpy()

    # -- solvers -------------------------------------------------------------------------------
    def _kernel(self, model=None):
        """The compiled copy (`vt_kernel.NetworkKernel`) of the VT's model, or None:
        `kernel: torch`, another model asked for (the torch path's float32 copy), a model it
        does not reproduce, or numba missing."""
        if self.cfg.kernel == "torch" or (model is not None and model is not self.model):
            return None
        return NetworkKernel.for_model(self.model)

    def _sequential_kernel(self, kernel, b: Batch):
        """`_sequential` through the compiled model, on the batch's raw arrays (each group of
        flights' held inputs made time-major in one pass, `vt_kernel.held_time_major`, in its
        own thread with `kernel_threads`): the same recursion, the networks in float64
        whatever `batch_network_dtype` (the torch path's option)."""
        B, N = b.valid.shape
        rho, beta = self.cfg.recursion(b.dt)
        gauss_newton = self.cfg.metric == "gauss_newton"
        valid = b.valid.numpy()
        x_all, u_all, z_all = (v.detach().numpy() for v in (b.state, b.controls, b.meas))
        same_valid = B > 1 and _same_flights(valid)
        # one state and controls shared by all flights (`stack_logs`' expanded views) and the
        # same dropouts: held once, (N, 1, m), and broadcast by the kernel
        one = None
        if same_valid and _shared_view(b.state) and _shared_view(b.controls):
            one = [held_time_major(a[:1], valid[:1]) for a in (x_all, u_all)]
        shared, evals, pre_counts = None, B * N, np.zeros(3, dtype=np.int64)
        if gauss_newton and same_valid and (one or (_copies(b.state) and _copies(b.controls))):
            # copies of one flight's state: the data-only metric once for all (as the torch path)
            x0, u0 = one or [held_time_major(a[:1], valid[:1]) for a in (x_all, u_all)]
            shared, pre_counts = kernel.preconditioner(x0[:, 0], u0[:, 0], self.r_inv)
            evals += N
        elif gauss_newton:
            evals += B * N
        coef = (rho, beta, b.dt, self.cfg.a_max, self.cfg.gauss_newton_gain, self.r_inv)

        def run(lo, hi):  # flights lo:hi, their time-major held inputs made here (in the thread)
            xs, us = one or [held_time_major(a[lo:hi], valid[lo:hi]) for a in (x_all, u_all)]
            zs = held_time_major(z_all[lo:hi], valid[lo:hi])
            return kernel.sequential(xs, us, zs, valid[lo:hi], shared, gauss_newton, coef)

        parts = _in_groups(run, B, self.cfg.kernel_threads)
        out, rnorm, counts = zip(*parts, strict=True)
        out, rnorm = (p[0] if len(p) == 1 else np.concatenate(p) for p in (out, rnorm))
        counts = sum(counts)
        add_counts(getattr(self.model.loads, "envelope", None), evals, counts + pre_counts)
        return out, rnorm, {"sweeps": N, "kernel": "numba"}

    def _sequential(self, b: Batch, x, u, z):
        B, N = b.valid.shape
        rho, beta = self.cfg.recursion(b.dt)
        lam = np.zeros((B, 3))
        w = np.zeros((B, 3))
        out = np.zeros((B, N, 3))
        resid = torch.empty(B, N, 3, dtype=torch.float64)  # norms once, after the loop
        valid = b.valid.numpy()
        model = self._batch_model()
        # data-only: one batched pass, not per step
        P_all = self._preconditioner_chunked(x, u, model=model)[0]
        # time-major copies: a step's (B, m) inputs contiguous, not strided N m apart
        xs, us, zs = (v.transpose(0, 1).contiguous() for v in (x, u, z))
        Ps = None if P_all is None else P_all.transpose(0, 1).contiguous()
        for n in range(N):
            out[:, n] = w
            G, resid[:, n] = self._step_forcing(xs[n], us[n], zs[n], w, Ps, n, model)
            ok = valid[:, n : n + 1]
            lam_new = rho * lam + beta * G
            lam = np.where(ok, lam_new, lam)
            w = np.where(ok, w + b.dt * _accel_dir(lam, self.cfg.a_max), w)
        return out, resid.norm(dim=-1).numpy(), {"sweeps": N}

    def _parallel(self, b: Batch, x, u, z):
        """Newton waveform relaxation on a window sliding along the flight.

        Each sweep evaluates the forcing at the previous sweep's trajectory over the window
        [n0, n0 + W) in one batched call and runs the 3-D recursion with it linearised.  The
        leading samples whose estimate no longer changes (< tol, every flight) are committed
        with the co-state they end with, and the window slides on by as many; samples that
        enter it start from the last estimate.  Their linearisation is taken twice: when they
        enter (the zero-wind one the gauss_newton metric has already, else J at the guess) and
        once more at the trajectory of their first sweep, which is within a few cm/s of the
        solution (`RELINEARISE_AT`).  With that near-Newton linearisation the whole window
        converges together, by ~2 decades a sweep, so the window spans the flight by default:
        5-7 sweeps for case 3 (50 s; tol 1e-7 to 1e-11) where the entry linearisation alone
        converged front first, ~85 samples a sweep, in ~60.
        """
        B, N = b.valid.shape
        rho, beta = self.cfg.recursion(b.dt)
        dt, a_max, W = b.dt, self.cfg.a_max, self.cfg.window
        lam, w = np.zeros((B, 3)), np.zeros((B, 3))
        out, rnorm = np.zeros((B, N, 3)), np.zeros((B, N))
        valid = b.valid.numpy()[..., None]
        P, M0, G0, r0 = self._preconditioner_chunked(x, u, z)  # data only: once for the flight
        dF0 = None if P is None else self._metric_linear(P, M0)
        win = _Window(B)
        n0, sweeps, evals, lin = 0, 0, 0, 0
        while n0 < N:
            # Refill the window only when it has shrunk to half: each refill is a model call of
            # its own (and a relinearisation next sweep), worth it for many samples, not few.
            n1 = min(n0 + (W if win.length <= W // 2 else win.length), N)
            if n0 + win.length < n1:
                self._enter(win, n0 + win.length, n1, w, dF0)
            if sweeps == 0 and G0 is not None and n1 - n0 == win.length:
                # the first window's guess is zero wind: its forcing came with the metric
                G = (self.cfg.gauss_newton_gain * P[:, :n1] @ G0[:, :n1, :, None])[..., 0]
                G, r, n_lin = G.numpy(), r0[:, :n1], 0
            else:
                G, r, n_lin = self._sweep_forcing(win, x, u, z, P, n0)
            evals, lin = evals + n1 - n0, lin + n_lin
            traj, lams, w_end = self._recursion(
                G, win.M, win.w_bar, valid[:, n0:n1], lam, w, rho, beta, dt, a_max
            )
            sweeps += 1
            change = np.abs(traj - win.w_bar).max(axis=(0, 2))
            over = np.flatnonzero(change >= self.cfg.tol)
            # >= 1: the first sample's estimate is the committed state itself, so every sweep
            # commits at least one sample and the solver cannot stall (at worst it is the
            # sequential recursion).  A non-finite sample is caught after the solve.
            k = max(1, int(over[0]) if over.size else n1 - n0)
            win.w_bar = traj
            win.age += 1
            out[:, n0 : n0 + k] = traj[:, :k]
            rnorm[:, n0 : n0 + k] = r[:, :k].norm(dim=-1).numpy()
            lam = lams[:, k - 1]
            w = traj[:, k] if k < n1 - n0 else w_end
            win.drop(k)
            n0 += k
        return (
            out,
            rnorm,
            {
                "sweeps": sweeps,
                "evaluations_per_sample": evals / max(N, 1),
                "linearisations_per_sample": lin / max(N, 1),
            },
        )

    def _enter(self, win, m0, m1, w, dF0):
        """Samples [m0, m1) join the window at the last estimate, with the zero-wind
        linearisation where there is one (else a placeholder: J is taken at their first
        sweep, `RELINEARISE_AT` then holds age 0)."""
        last = win.w_bar[:, -1] if win.length else w
        guess = np.repeat(last[:, None], m1 - m0, axis=1)
        M = np.zeros(guess.shape + (3,)) if dF0 is None else dF0[:, m0:m1]
        win.extend(guess, M)

    def _sweep_forcing(self, win, x, u, z, P, n0):
        """Forcing over the window at its trajectory, and the linearisation dF/dw taken
        afresh for the samples at an age in `RELINEARISE_AT` (contiguous: one call for them,
        one for each side).  Returns (G (B, L, 3), residuals (B, L, 3), samples relinearised)."""
        ages = RELINEARISE_AT if P is not None else (0, *RELINEARISE_AT)
        i0, i1 = win.length, win.length
        for a in ages:
            j0, j1 = win.relinearised(a)
            if j1 > j0:
                i0, i1 = (j0, j1) if i1 == i0 == win.length else (min(i0, j0), max(i1, j1))
        parts_G, parts_r = [], []
        for lo, hi, jac in ((0, i0, False), (i0, i1, True), (i1, win.length, False)):
            if hi <= lo:
                continue
            sl = slice(n0 + lo, n0 + hi)
            Ps = None if P is None else P[:, sl]
            w_bar = torch.from_numpy(win.w_bar[:, lo:hi])
            G, M, r = self._forcing(x[:, sl], u[:, sl], z[:, sl], w_bar, Ps, jac)
            if jac:
                win.M[:, lo:hi] = M
            parts_G.append(G)
            parts_r.append(r)
        return np.concatenate(parts_G, 1), torch.cat(parts_r, 1), i1 - i0

    @staticmethod
    def _recursion(G, M, w_bar, ok, lam, w, rho, beta, dt, a_max):
        """The 3-D recursion over one window with G linearised about w_bar; (B, W, 3) arrays.
        Returns w entering each sample, lam leaving it, and w after the last."""
        if w_bar.shape[0] == 1:
            return _recursion_one(
                G[0], M[0], w_bar[0], ok[0, :, 0], lam[0], w[0], rho, beta, dt, a_max
            )
        traj, lams = np.empty_like(w_bar), np.empty_like(w_bar)
        for n in range(w_bar.shape[1]):
            traj[:, n] = w
            g = G[:, n] + np.einsum("bij,bj->bi", M[:, n], w - w_bar[:, n])
            lam_new = rho * lam + beta * g
            lam = np.where(ok[:, n], lam_new, lam)
            w = np.where(ok[:, n], w + dt * _accel_dir(lam, a_max), w)
            lams[:, n] = lam
        return traj, lams, w

    def _use_parallel(self, b: Batch) -> bool:
        """Parallel-in-time pays for a few flights (per-call overhead dominates); for many
        flights at once each batched call is compute-bound and the ~7 model evaluations per
        sample of the sweeps cost more than the sequential solver's one."""
        if self.cfg.solver == "auto":
            return b.valid.shape[0] < self.cfg.auto_batch
        return self.cfg.solver == "parallel"

    # -- public ----------------------------------------------------------------------------------
    @without_gc
    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        """Wind estimates [m/s, NED] of a batch of flights by the variational technique, one
        WindEstimate per flight."""
        start = time.perf_counter()
        env = envelope_counter(self.model)
        parallel = self._use_parallel(b)
        kernel = None if parallel else self._kernel()
        if kernel is not None:  # holds the inputs itself
            wind, rnorm, info = self._sequential_kernel(kernel, b)
        else:
            x, u, z = (hold_last(v, b.valid) for v in (b.state, b.controls, b.meas))
            with torch.enable_grad():
                solve = self._parallel if parallel else self._sequential
                wind, rnorm, info = solve(b, x, u, z)
        wall = time.perf_counter() - start
        if not np.isfinite(wind).all():
            n = int(np.argmax(~np.isfinite(wind).all(-1).any(0)))
            raise RotorwindError(
                f"VT: non-finite wind estimate from t = {b.t[n]:.3f} s (the "
                "log leaves the model's domain there)"
            )
        per = [
            {"residual_rms_mps2": float(np.sqrt(np.mean(rnorm[i] ** 2)))} for i in range(len(wind))
        ]
        solver = "parallel" if parallel else "sequential"
        return finish("vt", b, wind, wall, env, asdict(self.cfg), per, {**info, "solver": solver})
