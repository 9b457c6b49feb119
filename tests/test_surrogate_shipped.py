"""The shipped networks in checkpoints/: what the estimators load by default."""

import math

import pytest
import torch

from rotorwind.paths import CHECKPOINT_DIR
from rotorwind.surrogate.data import Analytic
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle

pytestmark = pytest.mark.skipif(
    not (CHECKPOINT_DIR / "manifest.json").exists(),
    reason="no exported networks in checkpoints/ yet",
)


@pytest.fixture(scope="module")
def shipped():
    return load_coefficient_set()  # default folder and default vehicle: digest checked


def _box_grid(box, second, n=101):
    a = torch.linspace(*box["alpha"], n, dtype=torch.float64)
    b = torch.linspace(*box[second], n, dtype=torch.float64)
    A, B = torch.meshgrid(a, b, indexing="ij")
    return A.reshape(-1).clone().requires_grad_(), B.reshape(-1).clone().requires_grad_()


@pytest.mark.parametrize("group, second", [("shroud", "k"), ("rotor", "gamma")])
def test_outputs_and_input_gradients_are_finite_over_the_whole_box(shipped, group, second):
    a, b = _box_grid(shipped.box, second)
    y = getattr(shipped, group)(a, b)
    assert y.shape == (a.numel(), 6) and bool(torch.isfinite(y).all())
    for i in range(6):
        ga, gb = torch.autograd.grad(y[:, i].sum(), (a, b), retain_graph=True)
        assert bool(torch.isfinite(ga).all() and torch.isfinite(gb).all())


def test_shipped_networks_meet_the_target_on_fresh_points(shipped):
    """A quick spot check (verify_surrogates.py does the full one)."""
    P = default_vehicle()
    an = Analytic(P, shipped.controls_ref.tolist())
    gen = torch.Generator().manual_seed(987)
    for group, second in (("shroud", "k"), ("rotor", "gamma")):
        lo = torch.tensor([shipped.box["alpha"][0], shipped.box[second][0]], dtype=torch.float64)
        hi = torch.tensor([shipped.box["alpha"][1], shipped.box[second][1]], dtype=torch.float64)
        x = lo + torch.rand(20000, 2, generator=gen, dtype=torch.float64) * (hi - lo)
        y = an(group, x)
        with torch.no_grad():
            y_nn = getattr(shipped, group)(x[:, 0], x[:, 1])
        for i in range(6):
            vmax = float(y[:, i].abs().max())
            err = float((y_nn[:, i] - y[:, i]).abs().max())
            if vmax == 0.0:
                assert float(y_nn[:, i].abs().max()) == 0.0
            else:
                assert 100 * err / vmax < 1.0


def test_manifest_records_errors_below_target(shipped):
    for name, pct in shipped.max_errors.items():
        assert pct is not None and math.isfinite(pct) and pct < 1.0, name


@pytest.mark.parametrize("group, second", [("shroud", "k"), ("rotor", "gamma")])
def test_skipped_networks_change_nothing(shipped, group, second):
    """The zero-by-symmetry networks are skipped and `outputs` evaluates a subset: the
    values and input gradients equal the full stacked evaluation bit for bit."""
    from rotorwind.surrogate.networks import stacked_forward

    a, b = _box_grid(shipped.box, second, n=41)
    x = torch.stack((a, b), -1).unsqueeze(0).expand(6, -1, -1)
    full = stacked_forward(x, *shipped._groups[group]).T
    fast = shipped._evaluate_reference(group, a, b)  # the unfolded path skips bit for bit
    assert torch.equal(full, fast)
    assert len(shipped._live[group]) < 6  # something is skipped
    folded = getattr(shipped, group)(a, b)  # issue 14's folded path: equal to round-off
    assert float((folded - full).detach().abs().max()) <= 1e-12
    zero = full.detach().abs().amax(0) == 0  # the zero-by-symmetry columns stay exactly 0
    assert zero.any() and bool((folded.detach()[:, zero] == 0).all())
    forces = shipped._evaluate_reference(group, a, b, (0, 1, 2))
    assert torch.equal(forces[:, :3], full[:, :3])
    g_full = torch.autograd.grad(full[:, 2].sum(), (a, b), retain_graph=True)
    g_fast = torch.autograd.grad(forces[:, 2].sum(), (a, b))
    assert all(torch.equal(p, q) for p, q in zip(g_full, g_fast, strict=True))


def test_force_only_specific_force_equals_the_full_model(shipped):
    """g_NN from the force networks alone is the accelerometer output of the full model."""
    from rotorwind.estimation.nn_model import network_model

    model = network_model(default_vehicle(), shipped)
    gen = torch.Generator().manual_seed(0)
    x = torch.zeros(50, 12, dtype=torch.float64)
    x[:, 0] = 30.0
    x[:, :9] += 0.05 * torch.randn(50, 9, generator=gen, dtype=torch.float64)
    x[:, 4] -= 0.35  # near the 30 m/s trim pitch
    u = shipped.controls_ref.expand(50, 4) + 0.01 * torch.randn(
        50, 4, generator=gen, dtype=torch.float64
    )
    w = torch.randn(50, 3, generator=gen, dtype=torch.float64)
    assert torch.equal(model.specific_force(x, u, w), model.evaluate(x, u, w)[1])
