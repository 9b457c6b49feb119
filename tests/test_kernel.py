"""Issue 14: the simulator's flattened right-hand side (vehicle/kernel.py) is the reference
model's arithmetic: `VehicleModel(P, AnalyticLoads(P)).evaluate` on floats, and itself on
(B,) numpy arrays; a flight flown through it is the generic path's flight."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import yaml

from rotorwind.flight.simulate import simulate
from rotorwind.paths import CONF_DIR
from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.kernel import AUX_NAMES, AnalyticRHS
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.trim import trim_level

P = default_vehicle()
MODEL = VehicleModel(P, AnalyticLoads(P))
TRIM = trim_level(MODEL, 30.0)
SPREAD = np.array([3, 3, 3, 0.3, 0.3, 0.3, 0.5, 0.5, 0.5, 1, 1, 1])


def _points(n: int = 300, seed: int = 0):
    """States, controls and winds around the 30 m/s trim, every third near hover in still air
    (where the inflow floor and the eps of the flow angles matter), every fifth in a steep
    descent through the disc (vortex-ring floor active)."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        x = np.asarray(TRIM.state) + rng.normal(size=12) * SPREAD
        u = np.asarray(TRIM.controls) + rng.normal(size=4) * 0.05
        w = rng.normal(size=3) * 5
        if i % 3 == 0:
            x[:3], w[:] = rng.normal(size=3) * 0.5, 0.0
        if i % 5 == 0:
            x[:3], x[3:5] = (0.0, 0.0, 8.0 + rng.normal()), 0.0
        yield x, u, w


def _reference(x, u, w):
    xdot, acc, aux = MODEL.evaluate(tuple(x), tuple(u), tuple(w))
    return np.r_[xdot, acc, [aux[a] for a in AUX_NAMES]]


def test_float_kernel_is_the_reference_model():
    """x_dot, specific force and aux agree to round-off (measured 1.8e-15 relative)."""
    kernel = AnalyticRHS(P)
    worst = 0.0
    for x, u, w in _points():
        ref = _reference(x, u, w)
        got = np.r_[tuple(np.concatenate(kernel.evaluate(tuple(x), tuple(u), tuple(w))))]
        worst = max(worst, float(np.max(np.abs(got - ref) / (1 + np.abs(ref)))))
    assert worst < 1e-13


def test_array_kernel_is_the_float_kernel_per_flight():
    """(B,) arrays: each column is the float kernel's value (measured 2.5e-15 relative)."""
    pts = list(_points(200, seed=1))
    X, U, W = (np.array([p[i] for p in pts]).T for i in range(3))
    xdot, acc, aux = AnalyticRHS(P, arrays=True).evaluate(list(X), list(U), list(W))
    got = np.r_[np.array(xdot), np.array(acc), np.array(aux)]
    kernel = AnalyticRHS(P)
    ref = np.array(
        [np.concatenate(kernel.evaluate(tuple(x), tuple(u), tuple(w))) for x, u, w in pts]
    ).T
    assert np.max(np.abs(got - ref) / (1 + np.abs(ref))) < 1e-13


class _GenericLoads(AnalyticLoads):
    """The same loads under another type: the simulator takes the generic evaluate path."""


def test_flight_through_the_kernel_is_the_generic_flight():
    """2 s of turbulent flight (case 3's wind, 400 RK4 steps): the kernel's flight and the
    generic path's agree to 1e-12 (measured: state 7.1e-15, accel 2.3e-14)."""
    from rotorwind.flight.lqr import LQRConfig, StabilityAugmentation
    from rotorwind.flight.simulate import SimConfig
    from rotorwind.flight.wind import build_wind

    with open(CONF_DIR / "controller" / "lqr.yaml") as fh:
        lqr = LQRConfig.from_config(yaml.safe_load(fh), 30.0)
    cfg = SimConfig(0.005, 2, np.radians(80.0), (0.0, 45.0))
    wind = build_wind(
        {
            "mean_mps": [1.0, 1.0, -1.0],
            "turbulence": {"sigma_mps": [0.5] * 3, "scale_m": [100.0] * 3},
        },
        30.0,
        100.0,
    )
    wind_half = wind.sample(np.arange(801) * 0.0025, np.random.default_rng(3))
    sas = StabilityAugmentation(MODEL, TRIM, lqr)
    generic = VehicleModel(P, _GenericLoads(P))
    a = simulate(MODEL, copy.deepcopy(sas), wind_half, TRIM.state, 400, cfg)
    b = simulate(generic, copy.deepcopy(sas), wind_half, TRIM.state, 400, cfg)
    assert np.abs(a.state - TRIM.state).max() > 0.01  # the wind moved it
    for name in ("state", "state_dot", "controls", "accel"):
        assert np.abs(getattr(a, name) - getattr(b, name)).max() <= 1e-12, name
    for name in AUX_NAMES:
        assert a.aux[name] == pytest.approx(b.aux[name], rel=1e-12, abs=1e-12)
