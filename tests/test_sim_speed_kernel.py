"""Issue 14, the simulator's kernel made cheaper (vehicle/kernel.py): an RK4 stage's call is
the full call's x_dot, and the inflow solve's warm start (the last root as Newton's start where
the root is unique) finds the cold start's root."""

from __future__ import annotations

import numpy as np

from rotorwind.vehicle.dynamics import AnalyticLoads, VehicleModel
from rotorwind.vehicle.kernel import AnalyticRHS
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.trim import trim_level

P = default_vehicle()
TRIM = trim_level(VehicleModel(P, AnalyticLoads(P)), 30.0)
SPREAD = np.array([3, 3, 3, 0.3, 0.3, 0.3, 0.5, 0.5, 0.5, 1, 1, 1])


def _points(n: int, seed: int, walk: bool):
    """(x, u, w) around the 30 m/s trim: a random walk (consecutive calls of a flight) or
    independent draws, every fourth near hover and every fifth in steep descent through the
    disc (where the root may not be unique and the inflow floor acts)."""
    rng = np.random.default_rng(seed)
    x, u = np.asarray(TRIM.state, float), np.asarray(TRIM.controls, float)
    for i in range(n):
        if walk:
            x = x + rng.normal(size=12) * SPREAD * 0.01
            u = u + rng.normal(size=4) * 0.001
            yield x, u, np.zeros(3)
            continue
        xi = np.asarray(TRIM.state) + rng.normal(size=12) * SPREAD
        ui = np.asarray(TRIM.controls) + rng.normal(size=4) * 0.05
        if i % 4 == 0:
            xi[:3] = rng.normal(size=3) * 0.5
        if i % 5 == 0:
            xi[:3], xi[3:5] = (0.0, 0.0, 8.0 + rng.normal()), 0.0
        yield xi, ui, rng.normal(size=3) * 5


def _rel(a, b) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.max(np.abs(a - b) / (1 + np.abs(b))))


def test_stage_call_is_the_full_calls_x_dot():
    """full=False skips the aux and the torque only: x_dot bit for bit, floats and arrays."""
    pts = list(_points(40, 2, walk=False))
    kernel = AnalyticRHS(P)
    for x, u, w in pts:
        full = kernel.evaluate(tuple(x), tuple(u), tuple(w))[0]
        assert kernel.evaluate(tuple(x), tuple(u), tuple(w), False) == full
    X, U, W = (np.array([p[i] for p in pts]).T for i in range(3))
    arrays = AnalyticRHS(P, arrays=True)
    full = np.array(arrays.evaluate(X, U, W)[0])
    np.testing.assert_array_equal(np.array(arrays.evaluate(X, U, W, False)), full)


def _warm_against_cold(points) -> float:
    warm, cold = AnalyticRHS(P, warm_start=True), AnalyticRHS(P)
    worst = 0.0
    for x, u, w in points:
        a = np.concatenate(warm.evaluate(tuple(x), tuple(u), tuple(w)))
        b = np.concatenate(cold.evaluate(tuple(x), tuple(u), tuple(w)))
        worst = max(worst, _rel(a, b))
    return worst


def test_warm_start_finds_the_cold_root_along_a_flight():
    """Consecutive, nearby calls: same x_dot, force and aux to round-off (measured 5.0e-15
    relative: Newton stops within 1e-15 of the root from either start)."""
    assert _warm_against_cold(_points(300, 0, walk=True)) < 2e-14


def test_warm_start_finds_the_cold_root_after_jumps():
    """Independent draws (a start far from the root, hover, steep descent): the same root
    wherever it is used (measured 3.7e-15 relative)."""
    assert _warm_against_cold(_points(300, 1, walk=False)) < 2e-14


def test_array_warm_start_finds_the_cold_root():
    """(B,) arrays, a mix of unique and non-unique roots (descent flights): each flight's
    warm-started root is its cold-started one (measured 3.1e-15 relative; 80 % unique)."""
    pts = list(_points(200, 3, walk=False))
    X, U, W = (np.array([p[i] for p in pts]).T for i in range(3))
    warm, cold = AnalyticRHS(P, arrays=True, warm_start=True), AnalyticRHS(P, arrays=True)
    warm.evaluate(X * 1.01, U, W)  # the last roots: of a nearby state
    a = np.concatenate([np.array(v) for v in warm.evaluate(X, U, W)])
    b = np.concatenate([np.array(v) for v in cold.evaluate(X, U, W)])
    mu2 = (X[0] ** 2 + X[1] ** 2) / P.rotor.tip_speed**2
    assert not AnalyticRHS._unique(mu2, X[2] / P.rotor.tip_speed).all()  # both starts used
    assert _rel(a, b) < 2e-14


def test_no_warm_start_where_the_root_may_not_be_unique():
    """Steep descent (8 mu^2 < muz^2): the cold start, so the same bits as a cold kernel even
    after a call elsewhere."""
    x, u = np.asarray(TRIM.state, float), tuple(TRIM.controls)
    descent = x.copy()
    descent[:5] = 0.3, 0.0, 9.0, 0.0, 0.0
    warm, cold = AnalyticRHS(P, warm_start=True), AnalyticRHS(P)
    warm.evaluate(tuple(x), u, (0.0, 0.0, 0.0))
    mux, muz = 0.3 / P.rotor.tip_speed, 9.0 / P.rotor.tip_speed
    assert not AnalyticRHS._unique(mux * mux, muz)
    assert warm.evaluate(tuple(descent), u, (0.0, 0.0, 0.0)) == cold.evaluate(
        tuple(descent), u, (0.0, 0.0, 0.0)
    )


def test_momentum_equation_rises_where_the_root_is_called_unique():
    """The bound behind the warm start: with 8 mu^2 >= muz^2, F(li) = li (2 d + c1) - c0 has
    F' > 0 for every li (sampled on a grid), so it has one root; just outside the bound it
    need not (F' < 0 somewhere in steep descent)."""
    c1, floor = AnalyticRHS(P).k.AB2_2, P.rotor.vrs_min_inflow
    li = np.linspace(-1.0, 1.0, 20001)

    def slope(mu2, muz):
        lam = li - muz
        d_raw = np.sqrt(mu2 + lam * lam)
        return np.where(d_raw > floor, 2 * d_raw + 2 * li * lam / d_raw, 2 * floor) + c1

    rng = np.random.default_rng(4)
    for _ in range(200):
        muz = rng.uniform(-0.5, 0.5)
        mu2 = muz * muz / 8 * (1 + rng.uniform(0, 3))
        assert AnalyticRHS._unique(mu2, muz)
        assert slope(mu2, muz).min() > 0
    assert slope(0.0, 0.3).min() < 0  # hover-free steep descent: two roots possible
