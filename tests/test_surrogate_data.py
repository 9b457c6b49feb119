"""Surrogate data: boxes, splits, the zero-by-symmetry rule, gamma convention, config errors."""

import math

import pytest
import torch
from surrogate_fixtures import TINY_DATA, compose_train, tiny_data

from rotorwind.config import to_plain
from rotorwind.errors import ConfigError
from rotorwind.surrogate.data import GROUP_SLICE, NAMES, Analytic, DataSpec, build_data
from rotorwind.vehicle.coefficients import rotor_coefficients, shroud_rate_derivatives
from rotorwind.vehicle.params import default_vehicle


def spec_with(*overrides):
    return DataSpec.from_config(to_plain(compose_train(TINY_DATA + list(overrides)).data))


def test_splits_sizes_and_boxes():
    d = tiny_data()
    spec = d.spec
    assert d.splits["train"].x.shape == (12, spec.n_train, 2)
    assert d.splits["val"].y.shape == (12, spec.n_val)
    assert d.splits["grid"].n == spec.grid_points**2
    for g, s in GROUP_SLICE.items():
        box = spec.group_box(g)
        for split in d.splits.values():
            x = split.x[s]
            for j in range(2):
                assert float(x[..., j].min()) >= box[j][0]
                assert float(x[..., j].max()) <= box[j][1]
    # the grid covers the box edges, the splits are different draws
    assert float(d.splits["grid"].x[0, :, 0].min()) == -math.pi / 2
    assert not torch.equal(d.splits["train"].x[:, :100], d.splits["val"].x[:, :100])


def test_data_is_deterministic_in_the_seed():
    spec = spec_with()
    a, b = build_data(default_vehicle(), spec), build_data(default_vehicle(), spec)
    assert torch.equal(a.splits["train"].y, b.splits["train"].y)
    c = build_data(default_vehicle(), spec_with("data.seed=1"))
    assert not torch.equal(a.splits["train"].x, c.splits["train"].x)


def test_targets_are_the_analytic_models():
    d = tiny_data()
    x = d.splits["train"].x
    y = d.analytic("rotor", x[6])
    assert torch.equal(y.T, d.splits["train"].y[6:])
    c = [torch.tensor(v, dtype=torch.float64) for v in d.op.controls]
    direct = rotor_coefficients(x[6, :, 0], x[6, :, 1], c, default_vehicle())
    assert torch.equal(direct.T, d.splits["train"].y[6:])


def test_zero_by_symmetry_is_detected_from_the_data():
    d = tiny_data()
    zero = [n for n, z in zip(NAMES, d.zero.tolist(), strict=True) if z]
    assert zero == ["Cy", "Cl", "Cn", "CyT"]
    assert bool((d.out_std[d.zero] == 0).all()) and bool((d.out_mean[d.zero] == 0).all())
    ymax = d.splits["train"].y.abs().amax(1)
    assert bool((ymax[d.zero] == 0).all())
    # the tiny rotor moments are not zero: they are fitted relative to their own maximum
    for name in ("ClT", "CnT"):
        assert float(ymax[NAMES.index(name)]) > 1e-7


def test_negative_gamma_is_the_reversed_flow():
    """gamma < 0 at alpha is the same flow as gamma > 0 at alpha + pi (velocity reversed)."""
    d = tiny_data()
    P = default_vehicle()
    c = [torch.tensor(v, dtype=torch.float64) for v in d.op.controls]
    a = torch.linspace(-1.5, 1.5, 31, dtype=torch.float64)
    g = torch.full_like(a, 0.2)
    assert torch.allclose(
        rotor_coefficients(a, -g, c, P),
        rotor_coefficients(a + math.pi, g, c, P),
        rtol=0,
        atol=1e-15,
    )


def test_derivatives_are_stored_with_their_shapes():
    d = tiny_data()
    der = d.derivatives
    assert der.rotor_rate.shape == (6, 3) and der.rotor_control.shape == (6, 4)
    assert der.controls_ref.shape == (4,)
    assert torch.equal(der.shroud_rate, torch.as_tensor(shroud_rate_derivatives(default_vehicle())))
    assert bool(torch.isfinite(der.rotor_rate).all() and torch.isfinite(der.rotor_control).all())
    # collective mostly changes the thrust coefficient
    assert float(der.rotor_control[2, 2]) > 0.05


def test_papers_gamma_box_holds_a_jump_of_the_analytic_rotor_model():
    """Why the default gamma box is (-0.3, 0.3), not the paper's (-0.5, 0.5): in steep descent
    the momentum equation has three inflow roots and the coefficients jump (no continuous
    network can fit that to 1 %)."""
    d = tiny_data()
    c = [torch.tensor(v, dtype=torch.float64) for v in d.op.controls]
    a = torch.linspace(80.9, 81.05, 30001, dtype=torch.float64) * (math.pi / 180)
    czt = rotor_coefficients(a, torch.full_like(a, 0.45), c, default_vehicle())[:, 2]
    assert float((czt[1:] - czt[:-1]).abs().max()) > 0.02  # 1e-3 of a 0.13 maximum per 5e-6 deg


def test_unconverged_rotor_model_is_refused(monkeypatch):
    import rotorwind.surrogate.data as D

    real = D.rotor_coefficients

    def drifting(alpha, gamma, controls, P):  # as if more iterations still moved the result
        return real(alpha, gamma, controls, P) + 1e-6 * P.rotor.newton_iterations

    monkeypatch.setattr(D, "rotor_coefficients", drifting)
    with pytest.raises(ConfigError, match=r"data\.box\.gamma.*does not converge"):
        build_data(default_vehicle(), spec_with())


def test_convergence_check_accepts_the_default_box():
    """Over the default box the checked call returns the unchecked values, and they are
    converged: one more inflow Newton iteration moves none by more than 1e-10 relative."""
    import rotorwind.surrogate.data as D

    d = tiny_data()
    x = d.splits["grid"].x[6]
    an = Analytic(default_vehicle(), d.op.controls, check_convergence=True)
    y = an("rotor", x)  # no error
    plain = Analytic(default_vehicle(), d.op.controls, check_convergence=False)("rotor", x)
    assert torch.equal(y, plain) and bool(torch.isfinite(y).all())
    more = D.rotor_coefficients(x[..., 0], x[..., 1], an.controls, an._P_more)
    assert float(((y - more).abs() / (1e-3 + y.abs())).max()) <= 1e-10
    assert float(y.abs().max()) > 1e-3  # real coefficients, not an all-zero stand-in


@pytest.mark.parametrize(
    "override, key",
    [
        ("data.n_train=-5", "data.n_train"),
        ("data.n_val=1.5", "data.n_val"),
        ("data.box.alpha_deg=[10,-10]", "data.box.alpha_deg"),
        ("data.box.alpha_deg=[-120,90]", "data.box.alpha_deg[0]"),
        ("data.box.gamma=[0.1]", "data.box.gamma"),
        ("data.reference.speed_mps=0", "data.reference.speed_mps"),
        ("data.near_op.k=[1.8,1.2]", "data.near_op.k"),
        ("data.convergence_check=maybe", "data.convergence_check"),
    ],
)
def test_bad_data_config_names_the_key(override, key):
    with pytest.raises(ConfigError) as err:
        spec_with(override)
    assert err.value.key == key
