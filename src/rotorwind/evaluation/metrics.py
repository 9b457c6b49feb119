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


# s, how long a response must stay in the band, up to the end of the record, to count as
# settled; assumed: 5 leak times of the default VT (0.2 s), and 10x the time an undamped
# oscillation spends in the band per crossing (the literal VT form's triangle wave at a_MAX =
# 1 m/s^2 crosses a 5 cm/s band in 2 * 0.05 / 1 = 0.1 s, docs/figures/vt_forms.png)
SETTLE_HOLD_S = 1.0


def step_response(
    t: np.ndarray,
    est: np.ndarray,
    t_step: float,
    final: float,
    band: float,
    hold: float = SETTLE_HOLD_S,
) -> dict:
    """Overshoot beyond the final value [m/s] (in the step's direction) and settling time [s].

    est: (N,) one component; final: the true value after the step; band [m/s]. Settling is
    the last entry into |est - final| <= band after which the response stays inside until the
    end of the record, measured from t_step; the record must extend at least ``hold`` [s] past
    it, otherwise the response is not settled (None): a response that ends the record inside
    the band after leaving it again, or that enters it just before the end, has not settled.
    """
    after = t >= t_step
    e, ta = est[after], t[after]
    direction = np.sign(final - e[0]) or 1.0
    overshoot = float(max(0.0, np.max(direction * (e - final))))
    outside = np.flatnonzero(np.abs(e - final) > band)
    first_in = 0 if outside.size == 0 else outside[-1] + 1
    if first_in >= e.size or ta[-1] - ta[first_in] < hold - 1e-9:
        settle = None  # never settles within the record (or not for long enough to tell)
    else:
        settle = float(ta[first_in] - t_step)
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
