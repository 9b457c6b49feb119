"""Metrics of a wind estimate against the truth over a time window.  All arrays (N, 3) NED."""

from __future__ import annotations

import numpy as np


def window_mask(t: np.ndarray, window) -> np.ndarray:
    """Samples with window[0] <= t <= window[1]."""
    lo, hi = window
    mask = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    if not mask.any():
        raise ValueError(f"window {list(window)} s holds no sample of t in [{t[0]}, {t[-1]}]")
    return mask


def series_stats(w: np.ndarray) -> dict:
    return {"mean_mps": w.mean(0).tolist(), "std_mps": w.std(0).tolist()}


def error_stats(est: np.ndarray, truth: np.ndarray) -> dict:
    """rmse, max |error|, the mean error, and max |error| in % of each component's peak |truth|."""
    err = est - truth
    peak = np.abs(truth).max(0)
    with np.errstate(divide="ignore", invalid="ignore"):
        pct = np.where(peak > 0, 100 * np.abs(err).max(0) / peak, np.nan)
    return {
        "rmse_mps": np.sqrt((err**2).mean(0)).tolist(),
        "max_abs_err_mps": np.abs(err).max(0).tolist(),
        "mean_err_mps": (est.mean(0) - truth.mean(0)).tolist(),
        "max_err_pct_of_peak": [None if np.isnan(p) else float(p) for p in pct],
        "peak_abs_true_mps": peak.tolist(),
    }


def step_response(t: np.ndarray, est: np.ndarray, t_step: float, final: float, band: float) -> dict:
    """Overshoot beyond the final value (in the step's direction) and settling time.

    est: (N,) one component; final: the true value after the step; band: |est - final| within
    which the response counts as settled (from the settling time to the end).
    """
    after = t >= t_step
    e = est[after]
    direction = np.sign(final - est[after][0]) or 1.0
    overshoot = float(max(0.0, np.max(direction * (e - final))))
    outside = np.flatnonzero(np.abs(e - final) > band)
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == e.size - 1:
        settle = None  # never settles within the record
    else:
        settle = float(t[after][outside[-1] + 1] - t_step)
    return {"w_overshoot_mps": overshoot, "w_settle_time_s": settle}


def final_window(t, est, truth, seconds: float, tol: float | None = None) -> dict:
    """Mean error over the last `seconds` of the flight (where a converging estimate has
    settled) and, with tol, whether every component is within tol of the truth there."""
    mask = t >= t[-1] - seconds - 1e-9
    err = (est[mask] - truth[mask]).mean(0)
    out = {
        "final_window_s": [float(t[mask][0]), float(t[-1])],
        "final_mean_err_mps": err.tolist(),
        "final_abs_err_max_mps": float(np.abs(err).max()),
    }
    if tol is not None:
        out["tends_to_truth"] = bool(np.abs(err).max() <= tol)
    return out
