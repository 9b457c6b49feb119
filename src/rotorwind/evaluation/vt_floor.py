"""A hand-written floor for the VT's wall time (issue 14): its per-sample work on plain numpy.

For every sample of one flight, in sequence as the recursion needs: the live force networks
of g_NN (rotor at (alpha, gamma), shroud at (alpha, k); the same folded weights as
`NetworkCoefficientSet._evaluate`), their forward pass and one reverse pass (the VJP the VT
takes), then the co-state and wind update on Python floats (`vt._recursion_one`'s arithmetic).
The network inputs are the flight's own (alpha, gamma, k), taken from one batched model pass
at zero wind: what is left out is the physics around the networks (flow angles, inflow,
operating-point schedule, rigid body), so this is a lower bound of a numpy VT, not a VT.
"""

from __future__ import annotations

import math
import time

import numpy as np
import torch

from ..estimation.nn_model import FORCE_OUTPUTS


def numpy_networks(coefs, group: str):
    """(w0, b0, w1, b1, w2, c) of `group`'s live force networks as numpy arrays."""
    L, H, w0, b0, w1, b1, w2, c = coefs._fused(group, FORCE_OUTPUTS)
    # Layer 2 of the L networks as one block-diagonal (L H, L H) product: one BLAS call per
    # sample instead of an einsum (numpy's per-call cost dominates at these sizes).  The
    # folded set is already block-diagonal for the few force networks (export._BLOCK_DIAG_MAX).
    blocks = w1 if w1.dim() == 2 else torch.block_diag(*w1.unbind(0))
    return w0.numpy(), b0.numpy(), blocks.numpy(), b1.reshape(-1).numpy(), w2.numpy(), c.numpy()


def forward_vjp(net, x: np.ndarray, v: np.ndarray):
    """y (6,) at one input x (2,) and x's gradient of v . y (2,)."""
    w0, b0, w1, b1, w2, c = net
    h1 = np.tanh(x @ w0 + b0)
    h2 = np.tanh(h1 @ w1 + b1)
    y = h2 @ w2 + c
    g2 = (w2 @ v) * (1.0 - h2 * h2)
    g1 = (w1 @ g2) * (1.0 - h1 * h1)
    return y, w0 @ g1


def flight_inputs(model, x, u) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) rotor inputs (alpha, gamma) and shroud inputs (alpha, k) of the flight at zero
    wind, from one batched pass of the vehicle model."""
    with torch.no_grad():
        _, aux, _ = model._loads(x, u, torch.zeros(*x.shape[:-1], 3, dtype=x.dtype), False)
    a, g, k = (aux[n].reshape(-1).numpy() for n in ("alpha", "gamma", "k"))
    return np.stack([a, g], -1), np.stack([a, k], -1)


def vt_floor_seconds(coefs, model, x, u, z, dt: float, a_max: float, rho: float, beta: float):
    """Wall time [s] of the floor over one flight's N samples (x, u, z: (N, .) tensors)."""
    rot_in, shr_in = flight_inputs(model, x, u)
    rot, shr = numpy_networks(coefs, "rotor"), numpy_networks(coefs, "shroud")
    zs = z.numpy()
    v = np.zeros(6)
    start = time.perf_counter()
    l0 = l1 = l2 = w0 = w1 = w2 = 0.0
    for n in range(len(zs)):
        y_r, _ = forward_vjp(rot, rot_in[n], v)
        y_s, _ = forward_vjp(shr, shr_in[n], v)
        v = np.concatenate([zs[n] - y_r[:3] - y_s[:3], np.zeros(3)])  # residual-shaped VJP seed
        g0, g1, g2 = v[0], v[1], v[2]
        l0, l1, l2 = rho * l0 + beta * g0, rho * l1 + beta * g1, rho * l2 + beta * g2
        norm = math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
        if norm > 0:
            k = dt * a_max * math.tanh(norm) / norm
            w0, w1, w2 = w0 + k * l0, w1 + k * l1, w2 + k * l2
    return time.perf_counter() - start
