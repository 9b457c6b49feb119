"""The accelerometer filters' linearisation (`accel_linearise`): the compiled kernel's g, J_w
and J_x against torch autograd through the network model over the envelope, and the envelope
counter seeing each sample once either way."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_vt_kernel import _states

from rotorwind.estimation.accel_linearise import _rotation, _rotation_derivatives, linearise
from rotorwind.estimation.nn_model import network_model
from rotorwind.surrogate.export import load_coefficient_set
from rotorwind.vehicle.params import default_vehicle


@pytest.fixture(scope="module")
def model():
    params = default_vehicle()
    return network_model(params, load_coefficient_set(None, params))


def test_compiled_linearisation_equals_autograd(model):
    x, u, w = (torch.from_numpy(a) for a in _states(400, seed=3))
    counter = model.loads.envelope
    out = {}
    for kernel in ("auto", "torch"):
        counter.reset()
        out[kernel] = linearise(model, x, u, w, 128, kernel)
        out[kernel + "_counts"] = (counter.total, dict(counter.outside))
    (g, Jw, Jx), (g_r, Jw_r, Jx_r) = out["auto"], out["torch"]
    assert np.abs(g - g_r).max() <= 1e-12 * max(1.0, np.abs(g_r).max())
    # each sample to its own scale: at zero flow J ~ 3e4 1/s (measured 5.8e-10 absolute there,
    # ~2e-14 of it; elsewhere ~1e-15)
    for J, J_r in ((Jw, Jw_r), (Jx, Jx_r)):
        per = np.maximum(1.0, np.abs(J_r).max((1, 2)))
        assert (np.abs(J - J_r).max((1, 2)) <= 1e-12 * per).all()
    # every column: velocity (dual), attitude (closed form), roll and pitch rates (rate-seeded
    # duals); the yaw rate and the position do not enter the specific force
    scale = np.abs(Jx_r).max((0, 1))
    assert (scale[:8] > 1e-4).all() and not Jx_r[..., 8:].any() and not Jx[..., 8:].any()
    assert out["auto_counts"] == out["torch_counts"] and out["auto_counts"][0] == 400


def test_rotation_derivatives_are_the_rotations_slopes():
    """The factorised derivatives (R = R_z R_y R_x) against central differences of the
    project's rotation (`dynamics.rotation_body_to_ned`, through `_rotation`)."""
    rng = np.random.default_rng(1)
    ang = rng.uniform(-1.0, 1.0, (5, 3))
    dR = _rotation_derivatives(*ang.T)
    h = 1e-6
    for a in range(3):
        step = np.zeros(3)
        step[a] = h
        up, down = _rotation(*(ang + step).T), _rotation(*(ang - step).T)
        assert np.allclose(dR[:, a], (up - down) / (2 * h), atol=1e-9)
    R = _rotation(*ang.T)
    assert np.allclose(R @ R.swapaxes(-1, -2), np.eye(3), atol=1e-14)
    assert R[0, 2, 0] == pytest.approx(-np.sin(ang[0, 1]))  # R_31 = -sin theta
