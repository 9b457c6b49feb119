"""The accelerometer filters' linearisation: g, J_w = dg/dw and J_x = dg/dx of the specific
force g(x, u, w) along a trajectory (`ekf_accel`, `smoother`).

Two implementations of the same numbers: torch autograd through the vehicle model (three
batched reverse passes), and, where the model is the network model the VT kernel reproduces,
two passes of the compiled forward-mode kernel (`vt_kernel`): one with the duals seeded on the
relative velocity (g, J_w, hence dg/dv), one seeded on the rates (dg/d(p, q, r)).  The
attitude enters g only through the wind's body-axis components v_r = v - R_ib^T w, so its
columns are dg/dv_r d(v_r)/d(phi, theta, psi), in closed form; the position does not enter.
"""

from __future__ import annotations

import numpy as np
import torch

from ..vehicle.dynamics import rotation_body_to_ned
from .vt_kernel import NetworkKernel, add_counts


def linearise(model, x, u, w, chunk: int = 20000, kernel: str = "auto", count: bool = True):
    """g (N,3), J_w (N,3,3), J_x (N,3,12) at (x, u, w) (tensors (N,12), (N,4), (N,3)), numpy
    out.  kernel "auto": the compiled model where it reproduces `model`, else (and with
    "torch") autograd in chunks of `chunk` samples.  count: the compiled path adds its
    evaluations to the model's envelope counter (off where the caller's own torch pass at
    the same points counts them)."""
    k = compiled_kernel(model, kernel)
    if k is None:
        return _autograd(model, x, u, w, chunk)
    return _compiled(k, model, *(np.ascontiguousarray(t.numpy()) for t in (x, u, w)), count)


def compiled_kernel(model, kernel: str = "auto"):
    """The VT kernel of `model` where `linearise` uses it (kernel "auto"), else None."""
    return NetworkKernel.for_model(model) if kernel == "auto" else None


def grad_chunks(x, w, chunk: int):
    """(slice, x leaf, w leaf) for each chunk of `chunk` samples: detached copies of x and w
    there that require grad (the autograd linearisations' inputs)."""
    for i in range(0, len(x), chunk):
        sl = slice(i, i + chunk)
        yield (
            sl,
            x[sl].detach().clone().requires_grad_(True),
            w[sl].detach().clone().requires_grad_(True),
        )


def _autograd(model, x, u, w, chunk):
    """Three batched reverse passes a chunk (a sample's output depends on its own inputs)."""
    out = []
    for sl, xx, ww in grad_chunks(x, w, chunk):
        with torch.enable_grad():
            g = model.specific_force(xx, u[sl], ww)
            rows = [
                torch.autograd.grad(g[:, k].sum(), [xx, ww], retain_graph=k < 2) for k in range(3)
            ]
        Jx = torch.stack([r[0] for r in rows], 1)
        Jw = torch.stack([r[1] for r in rows], 1)
        out.append((g.detach().numpy(), Jw.numpy(), Jx.numpy()))
    return tuple(np.concatenate([o[k] for o in out]) for k in range(3))


def _compiled(kernel: NetworkKernel, model, x, u, w, count: bool = True):
    """`linearise` by the compiled kernel (module doc); the network evaluations are counted
    once a sample, as the torch model counts its forward pass."""
    g, Jw, counts = kernel.jacobian(x, u, w)
    _, Jr, _ = kernel.jacobian(x, u, w, seed=1)
    if count:
        add_counts(getattr(model.loads, "envelope", None), len(x), counts)
    R = _rotation(x[:, 3], x[:, 4], x[:, 5])  # (N, 3, 3) body -> NED
    Gv = -Jw @ R  # J_w = dg/dv_r dv_r/dw = -dg/dv_r R^T
    Jx = np.zeros((len(x), 3, 12))
    Jx[:, :, 0:3] = Gv
    # d(v_r)/d(angle) = -(dR/d angle)^T w
    dv = -np.einsum("naji,nj->nia", _rotation_derivatives(x[:, 3], x[:, 4], x[:, 5]), w)
    Jx[:, :, 3:6] = Gv @ dv
    Jx[:, :, 6:9] = Jr
    return g, Jw, Jx


def _trig(phi, theta, psi):
    """(cos phi, sin phi, cos theta, sin theta, cos psi, sin psi) of (N,) numpy arrays (the
    order of `dynamics.attitude_trig`, whose back-ends are floats and torch)."""
    return np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)


def _rotation(phi, theta, psi) -> np.ndarray:
    """R_ib (N, 3, 3), body -> NED: `dynamics.rotation_body_to_ned` on numpy arrays."""
    rows = rotation_body_to_ned(_trig(phi, theta, psi))
    return np.stack([np.stack(r, -1) for r in rows], -2)


def _rotation_derivatives(phi, theta, psi) -> np.ndarray:
    """dR_ib/d(phi, theta, psi) (N, 3 angles, 3, 3): R = R_z(psi) R_y(theta) R_x(phi)."""
    cf, sf, ct, st, cp, sp = _trig(phi, theta, psi)
    z, o = np.zeros_like(cf), np.ones_like(cf)

    def mat(rows):
        return np.stack([np.stack(r, -1) for r in rows], -2)

    Rx = mat([[o, z, z], [z, cf, -sf], [z, sf, cf]])
    Ry = mat([[ct, z, st], [z, o, z], [-st, z, ct]])
    Rz = mat([[cp, -sp, z], [sp, cp, z], [z, z, o]])
    dRx = mat([[z, z, z], [z, -sf, -cf], [z, cf, -sf]])
    dRy = mat([[-st, z, ct], [z, z, z], [-ct, z, -st]])
    dRz = mat([[-sp, -cp, z], [cp, -sp, z], [z, z, z]])
    return np.stack([Rz @ Ry @ dRx, Rz @ dRy @ Rx, dRz @ Ry @ Rx], 1)
