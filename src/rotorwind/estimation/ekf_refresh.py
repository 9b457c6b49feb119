"""The EKF's refresh rule: when a drifted estimate gets a new linearisation and gain.

A refresh comes when any of the 12 tested quantities (velocities, angles, rates, wind estimate)
moves more than `refresh_threshold` of its reference (`refresh_scales`) from the last
linearisation point; `_refresh_nodes` finds every refresh along a trajectory at once.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from numpy.lib.stride_tricks import sliding_window_view


def refresh_scales(model, cfg, x0, u0):
    """Reference values of the refresh test's 12 quantities (u, v, w, angles, rates, wind).

    The paper's references (V_f, pi/2, 0.01 V_f / D, V_f) are raised to
    floor * sigma / threshold where the sensor noise is larger: a drift the size of the
    noise is no change of operating point, and refreshing on it (the paper's 5 % of the
    rate reference is ~0.3 of the rate noise) only costs time.
    """
    with torch.no_grad():
        vf = float(model.evaluate(x0, u0, torch.zeros(3, dtype=x0.dtype))[2]["Vf"])
    rate = cfg.rate_ref_factor * vf / model.params.diameter
    paper = np.array([vf] * 3 + [math.pi / 2] * 3 + [rate] * 3 + [vf] * 3)
    sigma = np.concatenate([np.asarray(cfg.state_sigma[:9]), np.zeros(3)])
    return np.maximum(paper, cfg.refresh_noise_floor * sigma / cfg.refresh_threshold)


def _refresh_nodes(pts, lin, scales, threshold, band: int = 16):
    """Indices into pts (M, 12) where the sequential test refreshes, starting from lin (12,).

    The test is the sequential filter's, max |pt - lin| / scales > threshold, with lin reset
    to the point at each refresh.  Refreshes come every few samples once they start: from the
    first one on, the test of every point against the next `band` ones is one vectorised
    step, and the chain of refreshes then only follows those offsets (scanning on where a gap
    is longer than the band).  Before the first one a scan suffices (most windows of a steady
    flight have none: the band test there was most of this function's cost)."""
    M = len(pts)
    k = _scan(pts, 0, lin, scales, threshold)
    if k >= M:
        return []
    rest = pts[k:]
    ahead = sliding_window_view(np.concatenate([rest[1:], np.full((band, 12), np.nan)]), band, 0)
    over = np.max(np.abs(ahead.swapaxes(1, 2) - rest[:, None]) / scales, -1) > threshold
    step = np.where(over.any(1), over.argmax(1) + 1, 0)  # offset of the next from k + j, 0: > band
    events, k0 = [], k
    while k < M:
        events.append(k)
        s = step[k - k0]
        k = k + s if s else _scan(pts, k + 1 + band, pts[k], scales, threshold)
    return events


def _scan(pts, start, lin, scales, threshold, chunk: int = 32):
    """First index >= start where pts refreshes against lin (len(pts) if none); chunks double
    (a refresh is usually near, a long steady stretch is then a few vectorised passes)."""
    while start < len(pts):
        block = np.max(np.abs(pts[start : start + chunk] - lin) / scales, axis=1) > threshold
        if block.any():
            return start + int(block.argmax())
        start += chunk
        chunk *= 2
    return len(pts)
