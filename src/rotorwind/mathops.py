"""One physics source for two back-ends.

The vehicle equations are written once, on "components": either Python floats (the fast
single-flight simulator, where a torch op would cost ~1 us of overhead each) or torch tensors of
any batch shape (estimators, autograd Jacobians, batched flights).  `ops(x)` returns the matching
function namespace; `unpack`/`pack` convert a state vector to and from its components.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import torch

_FLOAT = SimpleNamespace(
    sin=math.sin,
    cos=math.cos,
    tan=math.tan,
    sqrt=math.sqrt,
    atan2=math.atan2,
    tanh=math.tanh,
    clamp_min=max,
    abs=abs,
    is_tensor=False,
)
_TORCH = SimpleNamespace(
    sin=torch.sin,
    cos=torch.cos,
    tan=torch.tan,
    sqrt=torch.sqrt,
    atan2=torch.atan2,
    tanh=torch.tanh,
    clamp_min=lambda x, lo: torch.clamp(x, min=lo),
    abs=torch.abs,
    is_tensor=True,
)


def ops(*xs):
    """Function namespace for the given components (torch if any of them is a tensor)."""
    for x in xs:
        if isinstance(x, torch.Tensor):
            return _TORCH
    return _FLOAT


def unpack(x):
    """Components of a vector: a tensor's last axis, or the items of a sequence of floats."""
    if isinstance(x, torch.Tensor):
        return x.unbind(-1)
    return tuple(x)


def pack(comps, like):
    """Inverse of `unpack`: a tensor stacked on the last axis, or a tuple of floats."""
    if isinstance(like, torch.Tensor):
        comps = [
            c if isinstance(c, torch.Tensor) else torch.full_like(like[..., 0], c) for c in comps
        ]
        return torch.stack(torch.broadcast_tensors(*comps), -1)
    return tuple(comps)
