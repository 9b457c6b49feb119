"""Issue 14.2: the folded network evaluation (`NetworkCoefficientSet._evaluate`: normalisation
folded into the first layer, out_std/out_mean and the column placement into the last) equals
the unfolded `stacked_forward` path to round-off, values and input gradients, for every
output subset the vehicle model asks for; the zero-by-symmetry columns stay exactly 0."""

from __future__ import annotations

import pytest
import torch

from rotorwind.estimation.nn_model import FORCE_OUTPUTS
from rotorwind.surrogate.export import load_coefficient_set

TOL = 1e-12  # measured max difference 2.5e-16 (values) and 6.1e-16 (gradients), 2000 samples


@pytest.fixture(scope="module")
def coefs():
    return load_coefficient_set()


def _inputs(coefs, group, shape, seed):
    """Random inputs over 1.2 x the training box (extrapolation included)."""
    gen = torch.Generator().manual_seed(seed)
    names = ("alpha", "k") if group == "shroud" else ("alpha", "gamma")
    out = []
    for n in names:
        lo, hi = coefs.box[n]
        mid, half = (lo + hi) / 2, 0.6 * (hi - lo)
        u = torch.rand(shape, generator=gen, dtype=torch.float64) * 2 - 1
        out.append((mid + half * u).requires_grad_(True))
    return out


@pytest.mark.parametrize("group", ["shroud", "rotor"])
@pytest.mark.parametrize("outputs", [None, FORCE_OUTPUTS, (2,), (0, 4)])
@pytest.mark.parametrize("shape", [(1,), (7, 13), (800,)])
def test_fast_equals_reference(coefs, group, outputs, shape):
    a, b = _inputs(coefs, group, shape, seed=len(shape) + shape[0])
    gy = torch.randn(*shape, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    fast = coefs._evaluate(group, a, b, outputs)
    ref = coefs._evaluate_reference(group, a, b, outputs)
    assert fast.shape == ref.shape == (*shape, 6)
    assert float((fast - ref).detach().abs().max()) <= TOL
    g_fast = torch.autograd.grad(fast, (a, b), gy)
    g_ref = torch.autograd.grad(ref, (a, b), gy)
    for gf, gr in zip(g_fast, g_ref, strict=True):
        assert float((gf - gr).abs().max()) <= TOL
    # columns not asked for, or zero by symmetry, are exactly zero with the reference
    zero = (ref.detach() == 0).all(dim=tuple(range(len(shape))))
    assert zero.any()  # C_y / C_l / C_n of the rotor and shroud vanish by the axial symmetry
    assert bool((fast.detach()[..., zero] == 0).all())


def test_broadcast_and_scalars(coefs):
    a = torch.linspace(-0.5, 0.5, 5, dtype=torch.float64)[:, None]
    b = torch.tensor(0.7, dtype=torch.float64)
    fast = coefs.shroud(a, b)
    ref = coefs._evaluate_reference("shroud", a, b)
    assert fast.shape == (5, 1, 6)
    assert float((fast - ref).detach().abs().max()) <= TOL
    assert coefs.rotor(0.1, 0.2).shape == (6,)
