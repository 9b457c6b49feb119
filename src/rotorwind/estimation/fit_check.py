"""Bias alarm: does the vehicle model fit the log, given the estimated wind? (issue 11 item 6)

A wrong model does not show in the accelerometer residual z_a - g_NN(x, u, w_hat) of an
estimator that fits it (the VT: 3 equations, 3 unknowns, the wind absorbs a wrong mass).  It
shows in what the wind was not fitted to: the moment equations of f_NN (the measured rates'
derivative against f_NN's p_dot, q_dot, r_dot at w_hat) and the velocity equations (the
measured velocities' derivative against f_NN's u_dot, v_dot, w_dot, which must agree with the
accelerometer).  Per window of `window_s` the mean residual of each of the 9 channels is
compared with its standard error from the sensor sigmas, inflated by a model-error floor:

    z = r / sqrt(SE^2 + floor^2),   r = (x(t1) - x(t0)) / T - <f_NN(x, u, w_hat)>_T

(the window mean of a derivative is exact from the end points, so 100 Hz rate noise does not
need differencing).  SE^2 = 2 sigma_x^2 / T^2 + sum_n a_n^2 s_n^2, with s_n the per-sample
spread of f_NN from the state noise (J_x sigma_x, one forward difference per noisy state) and
a_n the window-mean weights.  The alarm fires when max |z| over windows and channels exceeds
the two-sided Bonferroni bound of `false_alarm` over all tests: with the floor, z of a correct
model has a variance <= 1, so the false-alarm rate of a log is at most `false_alarm`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
import torch
from scipy import stats

from .. import config
from ..errors import ConfigError
from ..vehicle.dynamics import rotation_body_to_ned, wind_in_body

_log = logging.getLogger(__name__)

#: channel name, unit, group (floor key); order = the 9 columns of `residual_series`.
CHANNELS = (
    ("accel_x", "m/s^2", "accel"),
    ("accel_y", "m/s^2", "accel"),
    ("accel_z", "m/s^2", "accel"),
    ("u_dot", "m/s^2", "velocity"),
    ("v_dot", "m/s^2", "velocity"),
    ("w_dot", "m/s^2", "velocity"),
    ("p_dot", "rad/s^2", "rate"),
    ("q_dot", "rad/s^2", "rate"),
    ("r_dot", "rad/s^2", "rate"),
)
GROUPS = ("accel", "velocity", "rate")
DYN = (0, 1, 2, 6, 7, 8)  # state indices whose derivative f_NN predicts from the loads


@dataclass(frozen=True)
class FitCheckConfig:
    """Settings of the bias alarm (conf/fit_check.yaml)."""

    enabled: bool = True
    window_s: float = 10.0  # s
    start_s: float = 5.0  # s, estimator transient skipped
    false_alarm: float = 1e-3  # per log
    floor: tuple[float, float, float] = (
        0.01,
        0.01,
        0.01,
    )  # accel, velocity [m/s^2], rate [rad/s^2]
    max_sideslip_deg: float = 30.0  # deg, mean |beta| beyond the schedule's tested range

    @classmethod
    def from_config(cls, cfg, prefix: str = "fit_check.") -> FitCheckConfig:
        """From the `fit_check` block; ConfigError names a bad key."""
        cfg = config.to_plain(cfg)
        enabled = config.get(cfg, "enabled", prefix)
        if not isinstance(enabled, bool):
            raise ConfigError(prefix + "enabled", f"expected true or false, got {enabled!r}")
        floors = config.get(cfg, "floor", prefix)
        return cls(
            enabled=enabled,
            window_s=config.positive(cfg, "window_s", prefix),
            start_s=config.number(cfg, "start_s", prefix, lo=0.0),
            false_alarm=config.number(cfg, "false_alarm", prefix, lo=0.0, hi=1.0, strict_lo=True),
            floor=tuple(
                config.number(floors, f"{g}_{u}", prefix + "floor.", lo=0.0)
                for g, u in zip(GROUPS, ("mps2", "mps2", "radps2"), strict=True)
            ),
            max_sideslip_deg=config.number(cfg, "max_sideslip_deg", prefix, lo=0.0, hi=90.0),
        )


def _evaluate(model, x, u, w):
    """(9, N): g_NN (3) and f_NN's u, v, w, p, q, r derivatives (6) at numpy inputs."""
    with torch.no_grad():
        xdot, g, _ = model.evaluate(
            torch.as_tensor(x), torch.as_tensor(u), torch.as_tensor(w, dtype=torch.float64)
        )
    return np.concatenate([g.numpy(), xdot.numpy()[:, DYN]], 1).T


def model_series(model, state, controls, accel, wind, state_sigma, accel_sigma, step=0.1):
    """(model (9, N), spread (9, N)) [SI]: g_NN (3) at the estimated wind, and f_NN's 6
    load-driven derivatives at the wind that fits the accelerometer sample by sample
    (linearised: f + A (z_a - g), A = (df/dw) (dg/dw)^-1, forward differences of `step` m/s),
    so that an estimator's own wind noise does not show as model error (samples without
    accelerometer keep the estimated wind); spread: the per-sample
    standard deviation of each from the state and accelerometer noise (J sigma)."""
    x = np.nan_to_num(np.asarray(state, dtype=np.float64))
    u, w = np.nan_to_num(np.asarray(controls)), np.nan_to_num(np.asarray(wind))
    base = _evaluate(model, x, u, w)
    z = np.asarray(accel, dtype=np.float64)
    z = np.where(np.isfinite(z), z, base[:3].T)  # no accelerometer there: no correction
    J = np.stack([(_evaluate(model, x, u, w + step * e) - base) / step for e in np.eye(3)], -1)
    Jg, Jf = J[:3].transpose(1, 0, 2), J[3:].transpose(1, 0, 2)  # (N, 3, 3), (N, 6, 3)
    A = np.linalg.solve(Jg.transpose(0, 2, 1), Jf.transpose(0, 2, 1)).transpose(0, 2, 1)
    corrected = base.copy()
    corrected[3:] += np.einsum("nij,jn->in", A, z.T - base[:3])
    var = np.zeros_like(base)
    var[3:] = accel_sigma**2 * (A**2).sum(-1).T  # accelerometer noise through the correction
    for i, sigma in enumerate(state_sigma):
        if sigma > 0:  # a forward step of one sigma: the response to noise of that size
            xp = x.copy()
            xp[:, i] += sigma
            d = _evaluate(model, xp, u, w) - base
            d[3:] -= np.einsum("nij,jn->in", A, d[:3])
            var += d**2
    return corrected, np.sqrt(var)


def windows(t: np.ndarray, ok: np.ndarray, start: float, length: float) -> list[tuple[int, int]]:
    """(i0, i1) sample ranges of back-to-back windows of `length` s from `start` whose samples
    are all valid (a window holding a dropout is skipped); the last partial one is dropped."""
    out, edge = [], start
    while edge + length <= t[-1] + 1e-9:
        idx = np.flatnonzero((t >= edge - 1e-9) & (t <= edge + length + 1e-9))
        if idx.size >= 3 and ok[idx].all():
            out.append((int(idx[0]), int(idx[-1])))
        edge += length
    return out


def window_stats(t, meas, model, spread, meas_sigma, i0, i1, derivative: bool):
    """(mean residual, standard error) of one channel on samples i0..i1.

    derivative: meas is the measured state, the residual (meas[i1] - meas[i0]) / T minus the
    trapezoidal mean of the model's derivative; else the plain mean of meas - model."""
    n = i1 - i0 + 1
    if derivative:
        T = t[i1] - t[i0]
        a = np.full(n, 1.0 / (n - 1))
        a[[0, -1]] *= 0.5  # trapezoid weights: sum(a f) = integral / T on a uniform grid
        r = (meas[i1] - meas[i0]) / T - a @ model[i0 : i1 + 1]
        var = 2 * meas_sigma**2 / T**2 + (a * a) @ spread[i0 : i1 + 1] ** 2
    else:
        r = np.mean(meas[i0 : i1 + 1] - model[i0 : i1 + 1])
        var = (meas_sigma**2 + np.mean(spread[i0 : i1 + 1] ** 2)) / n
    return float(r), float(math.sqrt(var))


def z_threshold(false_alarm: float, tests: int) -> float:
    """Two-sided Bonferroni bound: P(max |z| > bound) <= false_alarm for `tests` N(0, 1)."""
    return float(stats.norm.isf(false_alarm / (2 * max(tests, 1))))


def check_fit(model, t, state, controls, accel, wind, state_sigma, accel_sigma, cfg):
    """The `model_fit` block of estimate.json (see the module docstring); units SI."""
    t = np.asarray(t, dtype=np.float64)
    base, spread = model_series(model, state, controls, accel, wind, state_sigma, accel_sigma)
    ok_state = np.isfinite(state).all(1) & np.isfinite(controls).all(1) & np.isfinite(wind).all(1)
    ok_accel = ok_state & np.isfinite(accel).all(1)
    rows, worst = [], None
    for c, (name, unit, group) in enumerate(CHANNELS):
        is_accel = group == "accel"
        ok = ok_accel if is_accel else ok_state
        meas = accel[:, c] if is_accel else np.asarray(state)[:, DYN[c - 3]]
        sigma = accel_sigma if is_accel else state_sigma[DYN[c - 3]]
        floor = cfg.floor[GROUPS.index(group)]
        for i0, i1 in windows(t, ok, cfg.start_s, cfg.window_s):
            r, se = window_stats(t, meas, base[c], spread[c], sigma, i0, i1, not is_accel)
            z = r / math.sqrt(se**2 + floor**2) if se > 0 or floor > 0 else math.inf * (r != 0)
            row = {
                "channel": name,
                "unit": unit,
                "window_s": [float(t[i0]), float(t[i1])],
                "residual": r,
                "se": se,
                "floor": floor,
                "z": z,
            }
            rows.append(row)
            if worst is None or abs(z) > abs(worst["z"]):
                worst = row
    return summarise(rows, worst, cfg)


def summarise(rows: list[dict], worst: dict | None, cfg: FitCheckConfig) -> dict:
    """Alarm decision and per-channel maxima from the window rows."""
    bound = z_threshold(cfg.false_alarm, len(rows))
    per_channel = {}
    for name, unit, _ in CHANNELS:
        mine = [r for r in rows if r["channel"] == name]
        if mine:
            per_channel[name] = {
                "unit": unit,
                "max_abs_z": max(abs(r["z"]) for r in mine),
                "max_abs_residual": max(abs(r["residual"]) for r in mine),
            }
    max_z = abs(worst["z"]) if worst else 0.0
    alarm = bool(rows) and max_z > bound
    out = {
        "alarm": alarm,
        "fits": None if not rows else not alarm,
        "statistic": "max |z| over windows and channels, z = r / sqrt(SE^2 + floor^2)",
        "max_abs_z": max_z,
        "z_threshold": bound,
        "false_alarm": cfg.false_alarm,
        "window_s": cfg.window_s,
        "tests": len(rows),
        "chi2": float(sum(r["z"] ** 2 for r in rows)),
        "worst": worst,
        "channels": per_channel,
        "windows": rows,
    }
    out["message"] = message(out)
    return out


def message(fit: dict) -> str:
    """One line saying whether the model fits the log, and where it fails worst."""
    if not fit["tests"]:
        return "model fit: not checked (no complete window of valid samples)"
    w = fit["worst"]
    where = (
        f"{w['channel']} residual {w['residual']:.3g} {w['unit']} in {w['window_s'][0]:.0f}-"
        f"{w['window_s'][1]:.0f} s (SE {w['se']:.2g}, floor {w['floor']:.2g})"
    )
    if fit["alarm"]:
        return (
            f"model does not fit the log: |z| = {fit['max_abs_z']:.1f} > {fit['z_threshold']:.1f}"
            f", {where}; the wind estimate is likely biased (wrong mass, drag, inertia or "
            "accelerometer bias?)"
        )
    return f"model fits the log: max |z| = {fit['max_abs_z']:.2f} <= {fit['z_threshold']:.1f}"


def warn_if_unfit(fit: dict, context: str = "estimate") -> None:
    """One warning line (logging) when the alarm fired."""
    if fit.get("alarm"):
        _log.warning("%s: %s", context, fit["message"])


def check_estimate(estimator, log, est, sensors, cfg: FitCheckConfig) -> dict:
    """`check_fit` on the state the estimator read (the exact one, noise-free, when the VT
    used `state_true`; else the measured one with the sensor sigmas) and its model."""
    used = est.diagnostics.get("state_used")
    if used is None and getattr(estimator, "name", "") == "vt":  # older factories: infer it
        used = "true" if estimator.cfg.use_true_state else "measured"
    if used == "true" and log.state_true is not None:
        state, sigma = log.state_true, (0.0,) * 12
    else:
        state, sigma = log.state, sensors.state_sigma
    return check_fit(
        estimator.model,
        log.t,
        state,
        log.controls,
        log.accel,
        est.wind,
        sigma,
        sensors.accel_sigma,
        cfg,
    )


def fit_config(block) -> FitCheckConfig:
    """The `fit_check` config block, or the shipped conf/fit_check/default.yaml when absent."""
    if block is None:
        from ..paths import load_group_option

        block = load_group_option("fit_check", "default", "fit_check")
    return FitCheckConfig.from_config(block)


def sideslip(state, wind, t, cfg: FitCheckConfig, min_airspeed: float = 5.0) -> dict:
    """Mean |sideslip| [deg] of the air-relative velocity at the estimated wind (t >= start_s,
    airspeed >= min_airspeed [m/s], where beta means something), against cfg.max_sideslip_deg.

    The operating-point schedule turns the rotor's cyclic and rate terms into the wind frame
    by beta (exact: the rotor is axisymmetric, `surrogate.schedule`); that is tested against
    direct sideslip trims up to 30 deg (tests/test_schedule_sideslip.py).  A log flown with a
    larger mean sideslip is flagged: beyond what was checked, not a confident wind."""
    x, w = np.asarray(state, float), np.asarray(wind, float)
    trig = [f(x[:, i]) for i in (3, 4, 5) for f in (np.cos, np.sin)]  # attitude_trig's order
    R = rotation_body_to_ned(trig)
    rel = np.stack([x[:, i] - b for i, b in enumerate(wind_in_body(R, *w.T))], 1)
    speed = np.linalg.norm(rel, axis=1)
    keep = (np.asarray(t) >= cfg.start_s) & (speed >= min_airspeed) & np.isfinite(speed)
    if not keep.any():
        return {"mean_abs_deg": None, "limit_deg": cfg.max_sideslip_deg, "exceeded": False}
    beta = np.degrees(np.arcsin(np.clip(rel[keep, 1] / speed[keep], -1.0, 1.0)))
    mean_abs = float(np.abs(beta).mean())
    out = {"mean_abs_deg": mean_abs, "limit_deg": cfg.max_sideslip_deg}
    out["exceeded"] = mean_abs > cfg.max_sideslip_deg
    if out["exceeded"]:
        out["message"] = (
            f"mean |sideslip| {mean_abs:.1f} deg is beyond the {cfg.max_sideslip_deg:.1f} deg up "
            "to which the estimator's operating-point schedule was checked against direct "
            "sideslip trims: the moment-equation estimators (EKF, smoother) are unverified there"
        )
    return out


def model_fit(estimator, log, est, sensors, block=None) -> dict | None:
    """The `model_fit` block of estimate.json, with one warning line when the alarm fires and
    one when the flight's sideslip is beyond the schedule's checked range (None when disabled)."""
    cfg = fit_config(block)
    if not cfg.enabled:
        return None
    fit = check_estimate(estimator, log, est, sensors, cfg)
    warn_if_unfit(fit, est.estimator.upper())
    fit["sideslip"] = sideslip(log.state, est.wind, log.t, cfg)
    if fit["sideslip"]["exceeded"]:
        _log.warning("%s: %s", est.estimator.upper(), fit["sideslip"]["message"])
    return fit
