"""The EKF's model linearisation: A = df/dx, H = df/dw of f_NN and the augmented system.

A, H by autograd or the paper's centred differences; A_a = [[A, H], [0, -I / T_w]] and
Q_a = blockdiag(H V H^T + Q_x, Q_w) (Eq. 33; F = H, turbulence enters the dynamics as wind does).

Q_w = q(V) I with q(V) = sigma_w^2 (max(V, V_min) / V_ref)^n at the design point's airspeed V.
Frozen turbulence (Taylor; the simulator's Dryden field is one, MODELING.md s.7) is a function
of the distance flown, so the wind the vehicle sees changes V times faster at V: the random-walk
intensity that matches its increments, 2 sigma^2 V / L, grows as V (n = 1).  A constant q (n = 0,
the paper's) is right at one speed only: the filter lags the turbulence more the faster it
flies.  Below V_min the wind's own evolution, not advection, sets its rate.
"""

from __future__ import annotations

import numpy as np
import torch

from ..vehicle.dynamics import attitude_trig, rotation_body_to_ned, wind_in_body
from ..vehicle.linear import batched_jacobian


def jacobians(model, method: str, x, u, w):
    """A (12,12), H (12,3) of f_NN at one point (1-D tensors) by `method` (EKFConfig.jacobian)."""
    if method == "autograd":
        with torch.enable_grad():
            _, (A, _, H) = batched_jacobian(model.rhs, [x, u, w], 12)
        return A.numpy(), H.numpy()
    # The paper's centred differences, all perturbations in one batched model call.
    z = torch.cat([x, w])
    h = 1e-6 * torch.clamp(z.abs(), min=1.0)
    pert = torch.cat([torch.diag(h), -torch.diag(h)])  # (30, 15)
    pts = z + pert
    f = model.rhs(pts[:, :12], u.expand(30, 4), pts[:, 12:])
    J = ((f[:15] - f[15:]) / (2 * h[:, None])).T.numpy()
    return J[:, :12], J[:, 12:]


def jacobians_many(model, method: str, x, u, w):
    """A (E,12,12), H (E,12,3) at E points (x (E,12), u (E,4), w (E,3)) in one model call:
    `jacobians` with the points along a leading axis (each point's outputs depend on its
    own inputs only, so one backward pass with identity cotangents gives every row)."""
    E = x.shape[0]
    if method == "autograd":
        with torch.enable_grad():
            reps = [v.detach()[:, None].expand(E, 12, v.shape[-1]).clone() for v in (x, u, w)]
            reps[0].requires_grad_(True)
            reps[2].requires_grad_(True)
            y = model.rhs(*reps)  # (E, 12 copies, 12)
            eye = torch.eye(12, dtype=y.dtype).expand(E, 12, 12)
            A, H = torch.autograd.grad(y, [reps[0], reps[2]], grad_outputs=eye)
        return A.numpy(), H.numpy()
    z = torch.cat([x, w], -1)  # (E, 15)
    h = 1e-6 * torch.clamp(z.abs(), min=1.0)
    pert = torch.cat([torch.diag_embed(h), -torch.diag_embed(h)], 1)  # (E, 30, 15)
    pts = z[:, None] + pert
    f = model.rhs(pts[..., :12], u[:, None].expand(E, 30, 4), pts[..., 12:])
    J = ((f[:, :15] - f[:, 15:]) / (2 * h[..., None])).transpose(1, 2).numpy()
    return J[..., :12], J[..., 12:]


def augmented(A: np.ndarray, H: np.ndarray, wind_decay: float) -> np.ndarray:
    """A_a (..., 15, 15) of the state augmented with the wind, A (..., 12, 12), wind_decay [1/s]."""
    Aa = np.zeros((*A.shape[:-2], 15, 15))
    Aa[..., :12, :12], Aa[..., :12, 12:] = A, H
    Aa[..., 12:, 12:] = -wind_decay * np.eye(3)
    return Aa


CONTROL_INTERPOLATIONS = ("linear", "hold")


def stage_controls(u0, u1, mode: str):
    """Controls at an RK4 step's start, midpoint and end from the samples u0 = u_n, u1 = u_n+1.

    "linear": the samples of a control law that runs between them (the simulator's, part of
    the right-hand side; an autopilot's faster loop logged at a lower rate): second order in
    dt where the law is smooth, where a hold is first order and lags it by dt / 2 (after a
    plan's corner the fast closed-loop mode moves u by ~1e-2 per 10 ms sample).  "hold": a
    zero-order hold at the log rate (a controller that runs at the log's rate)."""
    if mode == "hold":
        return u0, u0, u0
    return u0, (u0 + u1) / 2, u1


def airspeed(x, w) -> np.ndarray:
    """Airspeed |v_body - R_bi w| [m/s] (...,) at states x (..., 12) and NED winds w (..., 3)."""
    x, w = torch.as_tensor(x, dtype=torch.float64), torch.as_tensor(w, dtype=torch.float64)
    R = rotation_body_to_ned(attitude_trig(x[..., 3], x[..., 4], x[..., 5]))
    wb = wind_in_body(R, w[..., 0], w[..., 1], w[..., 2])
    rel = torch.stack([x[..., k] - wb[k] for k in range(3)], -1)
    return rel.norm(dim=-1).numpy()


def wind_intensity(cfg, speed) -> np.ndarray:
    """q(V) [m^2/s^3] of the wind random walk at airspeed(s) `speed` [m/s] (module docstring)."""
    v = np.maximum(np.asarray(speed, dtype=float), cfg.wind_process_min_speed)
    return cfg.wind_process_sigma**2 * (v / cfg.wind_process_ref_speed) ** cfg.wind_process_exponent


def process_noise(H: np.ndarray, cfg, speed) -> np.ndarray:
    """Q_a (..., 15, 15) = blockdiag(H V H^T + Q_x, q(V) I) for H (..., 12, 3) at the design
    airspeed(s) `speed` (...,) [m/s]; cfg an EKFConfig."""
    Q = np.zeros((*H.shape[:-2], 15, 15))
    Q[..., :12, :12] = H @ np.diag(np.square(cfg.turbulence_sigma)) @ H.swapaxes(-1, -2)
    Q[..., :12, :12] += np.diag(np.square(cfg.state_process_sigma))
    q = np.broadcast_to(wind_intensity(cfg, speed), H.shape[:-2])
    Q[..., 12:, 12:] = q[..., None, None] * np.eye(3)
    return Q
