"""The paper's coefficient networks (Eqs. 8-9): 2 linear inputs, two hidden layers of 20 tanh
units, one linear output, one network per coefficient.

The networks are stored stacked: layer l of all n networks is one weight tensor (n, fan_in,
fan_out) and one bias (n, 1, fan_out), evaluated with `torch.baddbmm`, so twelve networks cost
one batched product per layer and share no weight.  Input and output normalisation are part of
each network:

    x_n = 2 (x - lo) / (hi - lo) - 1          (the box mapped to [-1, 1])
    y   = out_mean + out_std * z(x_n)          (z: the raw network output)

A network whose coefficient is identically zero over its box (by the vehicle's axial symmetry)
keeps its weights but has out_mean = out_std = 0: it returns exactly 0 and an exactly zero
gradient, whatever its weights.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import nn

N_INPUTS = 2


def layer_sizes(hidden: Sequence[int]) -> list[int]:
    return [N_INPUTS, *[int(h) for h in hidden], 1]


def stacked_forward(
    x: torch.Tensor,
    weights: Sequence[torch.Tensor],
    biases: Sequence[torch.Tensor],
    in_lo: torch.Tensor,
    in_hi: torch.Tensor,
    out_mean: torch.Tensor,
    out_std: torch.Tensor,
) -> torch.Tensor:
    """Physical inputs x (n, B, 2) -> physical outputs (n, B) of n stacked networks.

    in_lo, in_hi: (n, 1, 2); out_mean, out_std: (n, 1).  The trained module and the loaded
    checkpoint both evaluate through this function, so their outputs agree bit for bit.
    """
    return torch.addcmul(
        out_mean, out_std, raw_forward(normalize_inputs(x, in_lo, in_hi), weights, biases)
    )


def normalize_inputs(x, in_lo, in_hi):
    return (x - in_lo) * (2.0 / (in_hi - in_lo)) - 1.0


def raw_forward(xn, weights, biases):
    """Normalised inputs (n, B, 2) -> raw outputs z (n, B)."""
    h = xn
    last = len(weights) - 1
    for i, (w, b) in enumerate(zip(weights, biases, strict=True)):
        h = torch.baddbmm(b, h, w)
        if i < last:
            h = torch.tanh(h)
    return h.squeeze(-1)


class _Layer(nn.Module):
    """One stacked layer: weight (n, fan_in, fan_out), bias (n, 1, fan_out)."""

    def __init__(self, weight: torch.Tensor, bias: torch.Tensor):
        super().__init__()
        self.weight = nn.Parameter(weight)
        self.bias = nn.Parameter(bias)


class StackedMLP(nn.Module):
    """n independent 2 -> hidden -> 1 tanh networks with their normalisation buffers.

    Initialisation: PyTorch's `nn.Linear` default, U(-1/sqrt(fan_in), 1/sqrt(fan_in)) for weights
    and biases, drawn per network from `generator`.
    """

    def __init__(
        self, n_nets: int, hidden: Sequence[int] = (20, 20), generator=None, dtype=torch.float64
    ):
        super().__init__()
        sizes = layer_sizes(hidden)
        self.n_nets = n_nets
        self.hidden = tuple(int(h) for h in hidden)
        self.layers = nn.ModuleList()
        for fan_in, fan_out in zip(sizes[:-1], sizes[1:], strict=True):
            bound = 1.0 / math.sqrt(fan_in)
            w = torch.rand(n_nets, fan_in, fan_out, generator=generator, dtype=dtype) * 2 - 1
            b = torch.rand(n_nets, 1, fan_out, generator=generator, dtype=dtype) * 2 - 1
            self.layers.append(_Layer(w * bound, b * bound))
        self.register_buffer("in_lo", torch.full((n_nets, 1, N_INPUTS), -1.0, dtype=dtype))
        self.register_buffer("in_hi", torch.full((n_nets, 1, N_INPUTS), 1.0, dtype=dtype))
        self.register_buffer("out_mean", torch.zeros(n_nets, 1, dtype=dtype))
        self.register_buffer("out_std", torch.ones(n_nets, 1, dtype=dtype))

    @property
    def weights(self) -> list[torch.Tensor]:
        return [layer.weight for layer in self.layers]

    @property
    def biases(self) -> list[torch.Tensor]:
        return [layer.bias for layer in self.layers]

    @property
    def n_params_per_net(self) -> int:
        return sum(p[0].numel() for p in self.parameters())

    def set_normalization(self, in_lo, in_hi, out_mean, out_std) -> None:
        """in_lo, in_hi: (n, 2) box corners; out_mean, out_std: (n,)."""
        with torch.no_grad():
            self.in_lo.copy_(torch.as_tensor(in_lo).reshape(self.n_nets, 1, N_INPUTS))
            self.in_hi.copy_(torch.as_tensor(in_hi).reshape(self.n_nets, 1, N_INPUTS))
            self.out_mean.copy_(torch.as_tensor(out_mean).reshape(self.n_nets, 1))
            self.out_std.copy_(torch.as_tensor(out_std).reshape(self.n_nets, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Physical inputs (n, B, 2) -> physical coefficients (n, B)."""
        return stacked_forward(
            x,
            list(self.weights),
            list(self.biases),
            self.in_lo,
            self.in_hi,
            self.out_mean,
            self.out_std,
        )

    def raw(self, xn: torch.Tensor, index: torch.Tensor | None = None) -> torch.Tensor:
        """Raw outputs z (m, B) from normalised inputs (m, B, 2) for the networks `index`
        (all when None): the standardised-target space the loss is computed in."""
        ws, bs = self.weights, self.biases
        if index is not None:
            ws = [w.index_select(0, index) for w in ws]
            bs = [b.index_select(0, index) for b in bs]
        return raw_forward(xn, ws, bs)

    def flat_parameters(self) -> torch.Tensor:
        """(n, P) copy of every network's parameters (layer by layer, weight then bias)."""
        return torch.cat([t.detach().reshape(self.n_nets, -1) for t in self._ordered()], 1)

    def load_flat_parameters(self, theta: torch.Tensor, index: torch.Tensor | None = None):
        """Write (m, P) flat parameters into the networks `index` (all when None)."""
        i = 0
        with torch.no_grad():
            for t in self._ordered():
                n = t[0].numel()
                block = theta[:, i : i + n].reshape(-1, *t.shape[1:])
                if index is None:
                    t.copy_(block)
                else:
                    t.index_copy_(0, index, block)
                i += n

    def _ordered(self):
        return list(self.parameters())  # layer by layer, weight then bias

    def _selected(self, index):
        ws, bs = self.weights, self.biases
        if index is not None:
            ws = [w.index_select(0, index) for w in ws]
            bs = [b.index_select(0, index) for b in bs]
        return ws, bs

    @staticmethod
    def _layer_inputs(xn, ws, bs):
        hs = [xn]  # input of each layer
        for w, b in zip(ws[:-1], bs[:-1], strict=True):
            hs.append(torch.tanh(torch.baddbmm(b, hs[-1], w)))
        return hs, torch.baddbmm(bs[-1], hs[-1], ws[-1]).squeeze(-1)

    @staticmethod
    def _fill_jacobian(hs, ws, delta, out):
        """Write d(scale * z)/dtheta into out (m, B, P), delta: (m, B, 1) row scale."""
        m, n = delta.shape[:2]
        offsets, o = [], 0
        for w in ws:
            offsets.append(o)
            o += w[0].numel() + w.shape[-1]
        for i in range(len(ws) - 1, -1, -1):
            h, (fi, fo), o = hs[i], ws[i].shape[1:], offsets[i]
            torch.mul(
                h.unsqueeze(-1),
                delta.unsqueeze(-2),
                out=out[:, :, o : o + fi * fo].unflatten(-1, (fi, fo)),
            )
            out[:, :, o + fi * fo : o + fi * fo + fo] = delta
            if i > 0:
                delta = torch.bmm(delta, ws[i].transpose(1, 2)) * (1 - h * h)
        return out

    @torch.no_grad()
    def jacobian(self, xn: torch.Tensor, index: torch.Tensor | None = None):
        """Raw outputs z (m, B) and their Jacobians dz/dtheta (m, B, P) per sample, in the
        order of `flat_parameters` (= `parameters()`), by backpropagation written out."""
        ws, bs = self._selected(index)
        hs, z = self._layer_inputs(xn, ws, bs)
        out = xn.new_empty(*z.shape, self.n_params_per_net)
        return z, self._fill_jacobian(hs, ws, torch.ones_like(z).unsqueeze(-1), out)

    @torch.no_grad()
    def gauss_newton(self, xn, z_target, p: float, index=None, chunk: int = 4096):
        """Gauss-Newton (IRLS) normal equations of mean |e|^p, e = z - z_target, per network:
        A = (p - 1) sum w J^T J, b = sum w e J, w = |e|^(p-2); also the losses (m,).
        J is formed chunk by chunk, scaled by sqrt(w) in place (one buffer, no copies)."""
        ws, bs = self._selected(index)
        m, n = z_target.shape
        P = self.n_params_per_net
        A = xn.new_zeros(m, P, P)
        b = xn.new_zeros(m, P)
        loss = xn.new_zeros(m)
        buf = xn.new_empty(m, min(chunk, n), P)
        for xc, zc in zip(xn.split(chunk, 1), z_target.split(chunk, 1), strict=True):
            hs, zz = self._layer_inputs(xc, ws, bs)
            e = zz - zc
            sw = e.abs().pow((p - 2) / 2) if p != 2 else torch.ones_like(e)  # sqrt(w)
            loss += (e.abs().pow(p) if p != 2 else e * e).sum(1)
            J = self._fill_jacobian(hs, ws, sw.unsqueeze(-1), buf[:, : e.shape[1]])
            A.baddbmm_(J.transpose(1, 2), J)
            b += torch.bmm(J.transpose(1, 2), (sw * e).unsqueeze(-1)).squeeze(-1)
        return A * (p - 1), b, loss / n
