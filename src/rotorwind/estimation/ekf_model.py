"""The EKF's model linearisation: A = df/dx, H = df/dw of f_NN and the augmented system.

A, H by autograd or the paper's centred differences; A_a = [[A, H], [0, -I / T_w]] and
Q_a = blockdiag(H V H^T + Q_x, Q_w) (Eq. 33; F = H, turbulence enters the dynamics as wind does).
"""

from __future__ import annotations

import numpy as np
import torch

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


def process_noise(H: np.ndarray, cfg) -> np.ndarray:
    """Q_a (..., 15, 15) = blockdiag(H V H^T + Q_x, Q_w) for H (..., 12, 3); cfg an EKFConfig."""
    Q = np.zeros((*H.shape[:-2], 15, 15))
    Q[..., :12, :12] = H @ np.diag(np.square(cfg.turbulence_sigma)) @ H.swapaxes(-1, -2)
    Q[..., :12, :12] += np.diag(np.square(cfg.state_process_sigma))
    Q[..., 12:, 12:] = cfg.wind_process_sigma**2 * np.eye(3)
    return Q
