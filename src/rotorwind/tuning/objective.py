"""The tuning objective: per flight, the rms of the 3-D wind error plus a weighted max error.

J = mean over flights of [ rms_t |e(t)| + max_weight * max_{t,k} |e_k(t)| ]   [m/s]

over each flight's window.  The rms term is what the mean and sigma bars of cases 2 and 3
measure, averaged over the flight; the max term is what the max-error bars of cases 1, 4 and 5
measure, and makes a setting lose that buys a small rms with rare large excursions.  With
max_weight = 1/4 the two terms are of one size for white noise (rms of 3 components = 1.7 sigma,
max of ~3 x 2000 samples ~ 3.8 sigma, times 1/4 ~ 0.95 sigma).  After a step the stepped
component's first `step_allowance_s` are left out of the max term: no estimator follows a
discontinuity at once (the error there is the step itself), and how fast it gets there is what
the rms measures.
"""

from __future__ import annotations

import numpy as np

from ..config import number
from ..errors import ConfigError


def settings(cfg: dict, prefix: str = "objective.") -> dict:
    """The objective's two constants, validated: max_weight [-], step_allowance_s [s]."""
    if not isinstance(cfg, dict):
        raise ConfigError(prefix.rstrip("."), "give max_weight and step_allowance_s")
    return {
        "max_weight": number(cfg, "max_weight", prefix, lo=0.0),
        "step_allowance_s": number(cfg, "step_allowance_s", prefix, lo=0.0),
    }


def max_mask(t: np.ndarray, flight: dict, allowance: float) -> np.ndarray:
    """(N, 3) bool: samples of each component that count in the max term."""
    keep = np.ones((t.size, 3), dtype=bool)
    step = (flight.get("wind") or {}).get("step")
    if step:
        t0 = float(step["t0_s"])
        inside = (t >= t0 - 1e-9) & (t < t0 + allowance)
        for k, delta in enumerate(step["delta_mps"]):
            if delta != 0.0:
                keep[inside, k] = False
    return keep


def flight_score(t: np.ndarray, est: np.ndarray, truth: np.ndarray, flight: dict, obj: dict):
    """{rms_mps, max_mps, score}: the two terms and their sum on one flight's window [m/s]."""
    lo, hi = flight["window_s"]
    win = (t >= lo - 1e-9) & (t <= hi + 1e-9)
    err = est[win] - truth[win]
    if not np.isfinite(err).all():
        return {"rms_mps": float("inf"), "max_mps": float("inf"), "score": float("inf")}
    rms = float(np.sqrt((err**2).sum(1).mean()))
    keep = max_mask(t[win], flight, obj["step_allowance_s"])
    peak = float(np.abs(err[keep]).max()) if keep.any() else 0.0
    return {"rms_mps": rms, "max_mps": peak, "score": rms + obj["max_weight"] * peak}


def objective(scores: dict[str, dict]) -> float:
    """Mean of the flights' scores [m/s]."""
    return float(np.mean([s["score"] for s in scores.values()]))
