"""Linearisation of a vehicle model: autograd Jacobians, with centred differences as a check."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from .dynamics import VehicleModel


@dataclass(frozen=True)
class Linearisation:
    """x_dot ~ f0 + A dx + B du + H dw at (x0, u0, w0)."""

    A: np.ndarray  # (12, 12)
    B: np.ndarray  # (12, 4)
    H: np.ndarray  # (12, 3)
    f0: np.ndarray  # (12,)


def batched_jacobian(fn, inputs, n_out: int):
    """Jacobians of fn(*inputs) -> (n_out,) w.r.t. each input (1-D tensors), by reverse mode.

    The inputs are replicated n_out times along a batch axis; one forward and ONE backward
    pass with identity cotangents give every row (instead of n_out separate passes).
    Returns (value (n_out,), [d value / d input_i (n_out, len(input_i))]).
    """
    reps = [x.detach().expand(n_out, *x.shape).clone().requires_grad_(True) for x in inputs]
    y = fn(*reps)
    eye = torch.eye(n_out, dtype=y.dtype)
    grads = torch.autograd.grad(y, reps, grad_outputs=eye, allow_unused=True)
    jac = [
        torch.zeros(n_out, x.shape[-1], dtype=y.dtype) if g is None else g
        for g, x in zip(grads, inputs, strict=True)
    ]
    return y[0].detach(), jac


def linearise_fd(model: VehicleModel, x, u, w=(0.0, 0.0, 0.0), h: float = 1e-6) -> Linearisation:
    """The paper's way: centred finite differences on the float path (step h, relative)."""
    args = [np.asarray(a, dtype=np.float64) for a in (x, u, w)]

    def f(*a):
        return np.asarray(model.rhs(*(tuple(v) for v in a)))

    jac = []
    for i, a in enumerate(args):
        cols = []
        for j in range(a.size):
            step = h * max(1.0, abs(a[j]))
            hi = [v.copy() for v in args]
            lo = [v.copy() for v in args]
            hi[i][j] += step
            lo[i][j] -= step
            cols.append((f(*hi) - f(*lo)) / (2 * step))
        jac.append(np.stack(cols, axis=1))
    return Linearisation(*jac, f(*args))
