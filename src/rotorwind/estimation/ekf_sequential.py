"""The EKF's sequential solver, the reference: Eq. (35) sample by sample with RK4."""

from __future__ import annotations

import numpy as np
import torch

from ..errors import RotorwindError
from . import ekf_model
from .base import Batch


def _initial_state(b: Batch, z: torch.Tensor) -> torch.Tensor:
    """x_e(0) = x(0) (paper): the log's known initial state when the batch carries one (a
    simulated flight starts from its trim), else the first valid measurement."""
    return b.x0 if b.x0 is not None else z[:, 0]


def sequential(flt, b: Batch, z, u, scales, starts):
    """The reference: Eq. (35) sample by sample with RK4, gains refreshed on the way; starts:
    each flight's `ekf_startup.Startup` (its gains before the first steady refresh)."""
    B, N = b.valid.shape
    valid = b.valid.to(torch.float64).unsqueeze(-1)
    dt = b.dt
    xe = _initial_state(b, z).clone()  # x_e(0) = x(0)
    we = torch.zeros(B, 3, dtype=torch.float64)
    K = torch.zeros(B, 15, 12, dtype=torch.float64)
    Pww = np.zeros((B, 3, 3))
    lin_pt = [None] * B
    refreshes = np.zeros(B, dtype=int)
    switch = [dict(zip(s.nodes, s.gains, strict=True)) for s in starts]
    wind = np.zeros((B, N, 3))
    pvar = np.zeros((B, N, 3))
    innov = np.zeros((B, N))

    def refresh(i, n):
        A, H = flt._jacobians(xe[i], u[i, n], we[i])
        Ki, P = flt.gain(A, H, float(flt.design_speed(xe[i], we[i])))
        K[i] = torch.from_numpy(Ki)
        Pww[i] = P[12:, 12:]
        lin_pt[i] = np.concatenate([xe[i, :9].numpy(), we[i].numpy()])
        refreshes[i] += 1

    def deriv(x, w, un, zz, ok):
        f = flt.model.rhs(x, un, w)
        e = (zz - x) * ok
        corr = torch.einsum("bij,bj->bi", K, e)
        return f + corr[:, :12], corr[:, 12:] - flt.wind_decay * w

    def take(i, n):
        """A start-up gain takes over at sample n (A, H stay the initial design's)."""
        Ki, P = switch[i][n]
        K[i] = torch.from_numpy(Ki)
        Pww[i] = P[12:, 12:]

    for i in range(B):
        refresh(i, 0)
        if 0 in switch[i]:
            take(i, 0)
    refreshes[:] = 0  # the initial design is not a refresh
    for n in range(N):
        wind[:, n] = we.numpy()
        pvar[:, n] = np.diagonal(Pww, axis1=1, axis2=2)
        innov[:, n] = ((z[:, n] - xe) * valid[:, n]).norm(dim=-1).numpy()
        pt = np.concatenate([xe[:, :9].numpy(), we.numpy()], axis=1)
        for i in range(B):
            if n < starts[i].end:  # start-up: the Riccati differential equation's gains
                if n > 0 and n in switch[i]:
                    take(i, n)
            elif n == starts[i].end and starts[i].active:  # the first steady refresh
                refresh(i, n)
            elif np.max(np.abs(pt[i] - lin_pt[i]) / scales) > flt.cfg.refresh_threshold:
                refresh(i, n)
        if n == N - 1:
            break
        u0, um, u1 = ekf_model.stage_controls(u[:, n], u[:, n + 1], flt.cfg.control_interpolation)
        z0, z1 = z[:, n], z[:, n + 1]
        ok0, ok1 = valid[:, n], valid[:, n + 1]
        zm, okm = (z0 + z1) / 2, ok0 * ok1
        k1 = deriv(xe, we, u0, z0, ok0)
        k2 = deriv(xe + dt / 2 * k1[0], we + dt / 2 * k1[1], um, zm, okm)
        k3 = deriv(xe + dt / 2 * k2[0], we + dt / 2 * k2[1], um, zm, okm)
        k4 = deriv(xe + dt * k3[0], we + dt * k3[1], u1, z1, ok1)
        xe = xe + dt / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        we = we + dt / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        if not bool(torch.isfinite(xe).all()):
            raise RotorwindError(f"EKF diverged at t = {b.t[n]:.2f} s")
    return wind, pvar, innov, refreshes, {"solver": "sequential"}
