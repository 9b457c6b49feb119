"""Accelerometer-aided wind filter (`ekf_accel`): the VT's measurement model in a Kalman filter.

    z_n = g_NN(x_meas,n, u_n, w_n) + v_n,   R_n = sigma_a^2 I + J_x,n Sigma_x J_x,n^T

z the measured body-axis specific force, x_meas the measured state (its sensor noise Sigma_x
enters through J_x = dg/dx), w the NED wind, whose process model is one of
`wind_process.MODELS` (random walk, integrated random walk, Gauss-Markov, Dryden).

The filter is an iterated linearised Kalman filter: g, J_w = dg/dw and J_x are evaluated for
all samples in one batched call (`accel_linearise`: the compiled network model, or torch
autograd) at a linearisation trajectory w_bar, the
linear problem is filtered (numpy, `linear_gaussian`), and the next pass is linearised at this
pass's estimate.  Pass 1 uses w_bar = 0.  Each pass's estimate at sample n depends only on the
measurements up to n and on the previous pass's estimate up to n, so the result stays causal.
The free constants of the wind model are fixed in the config or (``tune``) chosen by the
innovation likelihood of the log (`likelihood_tuning`; that choice looks at the whole log).

A sample with a non-finite input carries no measurement: the filter predicts through it and
the covariance grows.  `WindEstimate.extra["wind_std"]` (N, 3) is the posterior std of each
wind component [m/s].
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from .. import config
from ..errors import ConfigError, RotorwindError
from ..gcpause import without_gc
from . import ekf_model
from .accel_linearise import linearise
from .base import Batch, WindEstimate, envelope_counter, finish, hold_last
from .likelihood_tuning import TuningConfig, tune
from .linear_gaussian import kalman_filter, pseudo_measurements, rts_smoother, wind_moments
from .wind_process import MODELS, Prior, discretise, parameter_names


@dataclass(frozen=True)
class JointConfig:
    """The smoother's state-and-wind stage: passes (0: off); model-error noise of the velocity
    [m/s^2/sqrt(s)], angle [rad/s/sqrt(s)] and rate [rad/s^2/sqrt(s)] equations; the prior std
    of the initial body states in units of their sensor std."""

    passes: int = 2
    presmooth_s: float = 0.0  # s, centred moving average of the measured state that pass 1 is
    # linearised at (0: the measured state itself); in seconds so that it means the same at any rate
    velocity_sigma: float = 0.003
    angle_sigma: float = 1.0e-4
    rate_sigma: float = 0.003
    prior_factor: float = 10.0

    def presmooth_samples(self, dt: float) -> int:
        """The moving average's length in samples at step dt [s]: the odd number nearest below
        presmooth_s / dt + 1 (centred; 0.05 s at 100 Hz -> 5, at 50 Hz -> 3)."""
        return 2 * int(round(self.presmooth_s / dt, 6) // 2) + 1

    @property
    def process_sigma(self) -> tuple:
        """Per smoothed state (u v w, phi theta psi, p q r)."""
        return (self.velocity_sigma,) * 3 + (self.angle_sigma,) * 3 + (self.rate_sigma,) * 3

    @classmethod
    def from_config(cls, cfg, prefix: str = "estimator.joint.") -> JointConfig:
        """Validated JointConfig from the `joint` block; ConfigError names a bad key."""
        cfg = config.to_plain(cfg)
        if not isinstance(cfg, dict):
            raise ConfigError(prefix.rstrip("."), f"expected a mapping, got {cfg!r}")
        return cls(
            passes=int(config.number(cfg, "passes", prefix, lo=0)),
            presmooth_s=config.number(cfg, "presmooth_s", prefix, lo=0.0),
            **{
                k: config.positive(cfg, k, prefix)
                for k in ("velocity_sigma", "angle_sigma", "rate_sigma", "prior_factor")
            },
        )


@dataclass(frozen=True)
class AccelFilterConfig:
    state_sigma: tuple  # 12 sensor stds of the measured state (Sigma_x = diag sigma^2)
    accel_sigma: float = 0.05  # m/s^2
    state_noise_in_R: bool = True
    wind_model: str = "auto"  # one of MODELS, or auto: the likelihood picks among tuning.models
    wind_params: dict = field(default_factory=dict)  # model -> parameters (natural units)
    tune: bool = True
    tuning: TuningConfig = field(default_factory=TuningConfig)
    passes: int = 3
    tuned_passes: int = 1  # passes whose linearisation the likelihood (re)chooses the model at
    prior: Prior = field(default_factory=Prior)
    airspeed_floor: float = 5.0  # m/s
    chunk: int = 20000  # samples per batched linearisation call (memory)
    kernel: str = "auto"  # the linearisation: compiled (vt_kernel) where it can be | torch
    joint: JointConfig | None = None  # smoother only: the state-and-wind stage (smoother.py)
    model_error_std: tuple = (0.0, 0.0, 0.0)  # m/s, smoother only: added to the error bars

    @classmethod
    def from_config(cls, cfg, state_sigma, prefix: str = "estimator.") -> AccelFilterConfig:
        """Validated AccelFilterConfig from the estimator block (SI units); ConfigError names a bad
        key."""
        cfg = config.to_plain(cfg)
        wm = str(config.get(cfg, "wind_model", prefix))
        if wm not in (*MODELS, "auto"):
            raise ConfigError(prefix + "wind_model", f"unknown {wm!r}; one of {MODELS} or auto")
        raw = config.get(cfg, "wind_params", prefix)
        params = {
            m: config.vector(
                raw, m, len(parameter_names(m)), prefix + "wind_params.", lo=0.0, strict_lo=True
            )
            for m in MODELS
            if m in raw or m == wm
        }
        tune_on = config.get(cfg, "tune", prefix)
        if not isinstance(tune_on, bool):
            raise ConfigError(prefix + "tune", f"expected true or false, got {tune_on!r}")
        if wm == "auto" and not tune_on:
            raise ConfigError(prefix + "wind_model", "auto needs tune: true (the likelihood picks)")
        tcfg = dict(config.get(cfg, "tuning", prefix))
        if wm != "auto":
            tcfg["models"] = [wm]
        tcfg["start"] = {m: list(params.get(m, ())) for m in tcfg["models"]}
        for m in tcfg["models"]:
            if m not in params:
                raise ConfigError(prefix + f"wind_params.{m}", "missing (the tuning starts there)")
        flag = config.get(cfg, "state_noise_in_R", prefix)
        if not isinstance(flag, bool):
            raise ConfigError(prefix + "state_noise_in_R", f"expected true or false, got {flag!r}")
        return cls(
            state_sigma=tuple(float(s) for s in state_sigma),
            accel_sigma=config.positive(cfg, "accel_sigma_mps2", prefix),
            state_noise_in_R=flag,
            wind_model=wm,
            wind_params=params,
            tune=tune_on,
            tuning=TuningConfig.from_config(tcfg, prefix + "tuning."),
            passes=int(config.number(cfg, "linearisation_passes", prefix, lo=1)),
            tuned_passes=int(config.number(cfg, "tuned_passes", prefix, lo=1))
            if "tuned_passes" in cfg
            else 1,
            prior=Prior(
                config.positive(cfg, "initial_wind_sigma_mps", prefix),
                config.positive(cfg, "initial_wind_rate_sigma_mps2", prefix),
            ),
            airspeed_floor=config.positive(cfg, "airspeed_floor_mps", prefix),
            chunk=int(config.number(cfg, "linearisation_chunk_samples", prefix, lo=1)),
            kernel=config.choice(cfg, "kernel", ("auto", "torch"), prefix, "auto"),
            joint=_joint(cfg, prefix),
            model_error_std=config.vector(cfg, "model_error_std_mps", 3, prefix, lo=0.0)
            if "model_error_std_mps" in cfg
            else (0.0, 0.0, 0.0),
        )


def _joint(cfg: dict, prefix: str) -> JointConfig | None:
    """The smoother's `joint` block (absent: no state-and-wind stage, as for ekf_accel)."""
    return JointConfig.from_config(cfg["joint"], prefix + "joint.") if "joint" in cfg else None


def airspeed(x: np.ndarray, w: np.ndarray, ok: np.ndarray, floor: float) -> float:
    """Median airspeed |v_body - R_bi w| [m/s] over the measured samples, floored (the Dryden
    time scale tau = L / V)."""
    speed = float(np.median(ekf_model.airspeed(x[ok], w[ok]))) if ok.any() else floor
    return max(speed, floor)


class AccelKalmanFilter:
    """`ekf_accel`: the iterated accelerometer-aided wind filter (causal)."""

    name = "ekf_accel"
    smooth = False

    def __init__(self, model, cfg: AccelFilterConfig):
        if cfg.state_noise_in_R and any(s < 0 for s in cfg.state_sigma):
            raise ConfigError("sensors", "state sigmas must be >= 0")
        self.model, self.cfg = model, cfg
        self.sigma_x2 = np.square(np.asarray(cfg.state_sigma))

    # -- one flight ----------------------------------------------------------------------------
    def _measurements(self, lin, z, w_bar, ok, block):
        g, Jw, Jx = lin
        R = np.broadcast_to(self.cfg.accel_sigma**2 * np.eye(3), Jw.shape).copy()
        if self.cfg.state_noise_in_R:
            R += (Jx * self.sigma_x2) @ np.swapaxes(Jx, -1, -2)
        ok = ok & np.isfinite(g).all(-1) & np.isfinite(Jw).all((-1, -2))
        resid = np.where(ok[:, None], z - g, 0.0)
        Jw = np.where(ok[:, None, None], Jw, np.eye(3))
        R = np.where(ok[:, None, None], R, np.eye(3))
        return pseudo_measurements(Jw, resid, R, w_bar, ok, block)

    def _choose(self, lin, z, w_bar, ok, dt, V):
        """(model, theta, tuning table or None): fixed constants or the likelihood's choice."""
        cfg = self.cfg
        if not cfg.tune:
            return cfg.wind_model, np.asarray(cfg.wind_params[cfg.wind_model]), None
        block = cfg.tuning.block
        pm = self._measurements(lin, z, w_bar, ok, block)
        model, theta, table = tune(pm, dt * block, V, cfg.prior, cfg.tuning)
        return model, theta, table

    def _estimate(self, disc, pm):
        fr = kalman_filter(disc, pm)
        if self.smooth:
            xs, Ps = rts_smoother(disc, fr)
            w, cov = wind_moments(disc, xs, Ps)
        else:
            w, cov = wind_moments(disc, fr.xf, fr.Pf)
        return w, cov, float(fr.loglik[0])

    def estimate_one(self, x, u, z, ok, dt):
        """Wind (N,3), covariance (N,3,3) and diagnostics of one flight (numpy inputs)."""
        cfg = self.cfg
        N = len(z)
        xt, ut = torch.as_tensor(x), torch.as_tensor(u)
        w_bar = np.zeros((N, 3))
        changes, table, chosen = [], None, None
        for p in range(cfg.passes):
            lin = linearise(self.model, xt, ut, torch.as_tensor(w_bar), cfg.chunk, cfg.kernel)
            if p < cfg.tuned_passes:  # (re)choose at this pass's linearisation
                V = airspeed(x, w_bar, ok, cfg.airspeed_floor)
                chosen = self._choose(lin, z, w_bar, ok, dt, V)
                model, theta, table = chosen
                disc = discretise(model, theta[None], dt, V, cfg.prior)
            pm = self._measurements(lin, z, w_bar, ok, 1)
            w, cov, ll = self._estimate(disc, pm)
            if not np.isfinite(w).all():
                raise RotorwindError(
                    f"{self.name.upper()}: non-finite wind estimate (pass {p + 1})"
                )
            changes.append(float(np.abs(w - w_bar).max()))
            w_bar = w
        info = {
            "wind_model": model,
            "wind_params": dict(zip(parameter_names(model), theta.tolist(), strict=True)),
            "loglik_full_rate": ll,
            "airspeed_mps": V,
            "pass_change_mps": changes,
            "tuning": table,
        }
        return w, cov, info

    @without_gc
    def estimate_batch(self, b: Batch) -> list[WindEstimate]:
        """Wind estimates [m/s, NED] of a batch of flights from the accelerometer filter, one
        WindEstimate per flight."""
        start = time.perf_counter()
        env = envelope_counter(self.model)
        x = hold_last(b.state, b.valid).numpy()
        u = hold_last(b.controls, b.valid).numpy()
        z = torch.nan_to_num(b.meas).numpy()
        valid = b.valid.numpy()
        winds, extras, per = [], [], []
        for i in range(len(valid)):
            w, cov, info = self.estimate_one(x[i], u[i], z[i], valid[i], b.dt)
            winds.append(w)
            std = np.sqrt(np.maximum(np.diagonal(cov, axis1=-2, axis2=-1), 0.0))
            extras.append({"wind_std": std, "wind_cov": cov})
            per.append(info)
        return finish(
            self.name,
            b,
            np.stack(winds),
            time.perf_counter() - start,
            env,
            _plain_config(self.cfg),
            per,
            {},
            extras,
        )


def _plain_config(cfg: AccelFilterConfig) -> dict:
    out = asdict(cfg)
    out["wind_params"] = {k: list(v) for k, v in cfg.wind_params.items()}
    return out
