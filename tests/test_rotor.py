"""Coaxial rigid-rotor blade-element model (MODELING.md s.3): closed forms against direct
numerical quadrature of the same blade-element integrals, textbook limits, symmetries, the
float/torch back-ends and the momentum-theory inflow solver.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.rotor import (
    BladeConstants,
    blade_coefficients,
    coaxial_loads,
    solve_inflow,
    thrust_at_zero_inflow,
)

P = default_vehicle()
RP = P.rotor
K = BladeConstants.of(RP)
NAMES = ("CT", "CH", "CY", "CL", "CM", "CQ")
# Hover thrust coefficient of the whole vehicle (weight), both rotors as one disc.
CT_HOVER = P.mass * 9.81 / (P.rho * RP.disc_area * RP.tip_speed**2)
LAMBDA_HOVER = math.sqrt(CT_HOVER / 2)


# --------------------------------------------------------------------------- quadrature


def quadrature(mux, muy, lam, pb, qb, th0, thtw, th1c, th1s, s, rp, nx=64, npsi=256):
    """The six coefficients by Gauss-Legendre in x on [x0, 1] and a uniform azimuth mean.

    Written from the integrands of MODELING.md s.3 only (nothing from rotor.py).  The
    integrands are polynomials of degree <= 5 in x and trigonometric polynomials of degree <= 4
    in psi, so both rules are exact: the results differ from the closed forms by round-off.
    Returns (values, scales): each (6, n); a scale is the same integral of |integrand|, the
    natural size of the round-off of that coefficient.
    """
    a, delta, x0 = rp.lift_slope, rp.profile_drag, rp.x0
    sigma = rp.blades * rp.chord / (math.pi * rp.radius)
    g, wg = np.polynomial.legendre.leggauss(nx)
    x = (x0 + (1 - x0) * (g + 1) / 2)[None, :, None]
    wx = wg * (1 - x0) / 2
    psi = (2 * np.pi * np.arange(npsi) / npsi)[None, None, :]
    sp, cp = np.sin(psi), np.cos(psi)
    c = [np.asarray(v, dtype=float).reshape(-1, 1, 1) for v in (mux, muy, lam, pb, qb)]
    mux, muy, lam, pb, qb = c
    th0, thtw, th1c, th1s = (
        np.asarray(v, dtype=float).reshape(-1, 1, 1) for v in (th0, thtw, th1c, th1s)
    )
    uT = x + mux * sp + s * muy * cp
    uP = lam - x * (s * pb * sp + qb * cp)
    theta = th0 + thtw * x + th1c * cp + th1s * sp
    lift = uT**2 * theta - uT * uP
    drag = a * (uT * uP * theta - uP**2) + delta * uT**2
    A = a * sigma / 2

    def mean(f):
        return np.einsum("nxp,x->n", f, wx) / npsi

    terms = (
        (A, lift),
        (sigma / 2, drag * sp),
        (-(sigma / 2) * s, drag * cp),
        (-A * s, lift * x * sp),
        (-A, lift * x * cp),
        (sigma / 2, drag * x),
    )
    order = (0, 1, 2, 3, 4, 5)  # CT, CH, CY, CL, CM, CQ
    vals = np.array([terms[i][0] * mean(terms[i][1]) for i in order])
    scales = np.array([abs(terms[i][0]) * mean(np.abs(terms[i][1])) for i in order])
    return vals, scales


def random_inputs(rng, n):
    """Random flight conditions and blade pitch over (and beyond) the flight envelope."""
    return dict(
        mux=rng.uniform(-0.35, 0.35, n),
        muy=rng.uniform(-0.35, 0.35, n),
        lam=rng.uniform(-0.1, 0.2, n),
        pb=rng.uniform(-0.05, 0.05, n),
        qb=rng.uniform(-0.05, 0.05, n),
        th0=rng.uniform(0.0, 0.5, n),
        thtw=rng.uniform(-0.3, 0.0, n),
        th1c=rng.uniform(-0.1, 0.1, n),
        th1s=rng.uniform(-0.1, 0.1, n),
    )


def closed(d, s, k=K):
    """The closed forms of rotor.py on the same inputs, shape (6, n)."""
    args = [d[n] for n in ("mux", "muy", "lam", "pb", "qb", "th0", "thtw", "th1c", "th1s")]
    return np.array(blade_coefficients(*args, s, k))


# --------------------------------------------------------------------------- constants


def test_blade_constants_match_their_definitions():
    """B_n = (1 - x0^n)/n, A = a sigma/2, sd = sigma delta, x0 = 0.125/0.55, sigma = 0.104."""
    x0 = 0.125 / 0.55
    assert RP.x0 == pytest.approx(x0, rel=1e-15)
    sigma = 3 * 0.06 / (math.pi * 0.55)
    assert sigma == pytest.approx(0.104, abs=5e-4)
    for n in (1, 2, 3, 4):
        assert getattr(K, f"B{n}") == pytest.approx((1 - x0**n) / n, rel=1e-14)
    assert K.A == pytest.approx(5.7 * sigma / 2, rel=1e-14)
    assert K.sd == pytest.approx(sigma * 0.010, rel=1e-14)


# --------------------------------------------------------------------------- closed forms


@pytest.mark.parametrize("s", [1.0, -1.0])
def test_closed_forms_equal_quadrature(s):
    """All six closed forms equal the quadrature of the same integrals to round-off (1e-12 of
    the size of the integrand), for 200 random conditions and both rotation senses."""
    rng = np.random.default_rng(20240 + int(s))
    d = random_inputs(rng, 200)
    q, scale = quadrature(**d, s=s, rp=RP)
    c = closed(d, s)
    err = np.abs(c - q) / scale
    worst = err.max(axis=1)
    assert np.all(worst < 1e-12), dict(zip(NAMES, worst, strict=True))
    # The coefficients are not trivially small: the check has teeth.
    assert np.all(np.abs(q).max(axis=1) > 1e-4)


def test_closed_forms_equal_quadrature_with_no_root_cutout():
    """Same check at x0 = 0 (B_n = 1/n), where CT becomes the textbook form."""
    rp0 = dataclasses.replace(RP, x0=0.0)
    d = random_inputs(np.random.default_rng(7), 100)
    q, scale = quadrature(**d, s=1.0, rp=rp0)
    c = closed(d, 1.0, BladeConstants.of(rp0))
    assert np.max(np.abs(c - q) / scale) < 1e-12


def test_thrust_reduces_to_padfield_without_root_cutout():
    """x0 = 0, s = 1, mu_y = 0, zero rates: CT = A[th0(1/3 + mu^2/2) + thtw(1/4 + mu^2/4)
    + mux th1s/2 - lam/2] (Padfield, Helicopter Flight Dynamics, Eq. 3.79 family)."""
    k0 = BladeConstants.of(dataclasses.replace(RP, x0=0.0))
    rng = np.random.default_rng(3)
    n = 100
    mux, lam = rng.uniform(-0.3, 0.3, n), rng.uniform(-0.05, 0.15, n)
    th0, thtw = rng.uniform(0, 0.5, n), rng.uniform(-0.3, 0, n)
    th1c, th1s = rng.uniform(-0.1, 0.1, n), rng.uniform(-0.1, 0.1, n)
    z = np.zeros(n)
    CT = blade_coefficients(mux, z, lam, z, z, th0, thtw, th1c, th1s, 1.0, k0)[0]
    mu2 = mux**2
    A = RP.lift_slope * RP.solidity / 2
    ref = A * (th0 * (1 / 3 + mu2 / 2) + thtw * (1 / 4 + mu2 / 4) + mux * th1s / 2 - lam / 2)
    np.testing.assert_allclose(CT, ref, rtol=1e-13, atol=1e-16)


def test_thrust_at_zero_inflow_is_the_lambda_free_part():
    """CT = c0 - A B2 lambda exactly (the split used by the inflow solver)."""
    d = random_inputs(np.random.default_rng(11), 50)
    for s in (1.0, -1.0):
        CT = closed(d, s)[0]
        c0 = thrust_at_zero_inflow(
            d["mux"], d["muy"], d["pb"], d["qb"], d["th0"], d["thtw"], d["th1c"], d["th1s"], s, K
        )
        np.testing.assert_allclose(CT, c0 - K.A * K.B2 * d["lam"], rtol=1e-13, atol=1e-16)


def test_hover_torque_is_induced_plus_profile():
    """Hover (mu = 0, no rates, no cyclic): CQ = lam CT + sigma delta B4 / 2 exactly, so
    CQ/CT = lam + CQ0/CT (induced plus profile torque)."""
    rng = np.random.default_rng(5)
    n = 50
    th0, thtw, lam = rng.uniform(0.1, 0.5, n), rng.uniform(-0.3, 0, n), rng.uniform(0, 0.15, n)
    z = np.zeros(n)
    for s in (1.0, -1.0):
        CT, CH, CY, CL, CM, CQ = blade_coefficients(z, z, lam, z, z, th0, thtw, z, z, s, K)
        np.testing.assert_allclose(CQ, lam * CT + K.sd * K.B4 / 2, rtol=1e-13, atol=1e-17)
        # No in-plane force or hub moment in axisymmetric hover.
        for c in (CH, CY, CL, CM):
            assert np.max(np.abs(c)) < 1e-17


def test_mirror_symmetry_of_one_rotor():
    """Mirror y -> -y: the rotation sense flips (s -> -s), mu_y -> -mu_y, p -> -p, q and the
    pitch (th0, thtw, th1c, th1s at the same azimuth) unchanged.  u_T, u_P and theta are then
    the same functions of (x, psi), so CT, CH, CM, CQ are unchanged and CY, CL change sign."""
    d = random_inputs(np.random.default_rng(13), 100)
    m = dict(d, muy=-d["muy"], pb=-d["pb"])
    for s in (1.0, -1.0):
        c, cm = closed(d, s), closed(m, -s)
        expect = c * np.array([1, 1, -1, -1, 1, 1])[:, None]
        np.testing.assert_allclose(cm, expect, rtol=1e-13, atol=1e-17)


def test_half_turn_symmetry_of_one_rotor():
    """Turn the problem by 180 deg about the shaft (psi -> psi + pi): negating mu_x, mu_y,
    p, q, th1c, th1s leaves the integrands unchanged at the turned azimuth, so CT, CQ are
    unchanged and the in-plane forces and hub moments (CH, CY, CL, CM) change sign."""
    d = random_inputs(np.random.default_rng(17), 100)
    m = dict(d, **{k: -d[k] for k in ("mux", "muy", "pb", "qb", "th1c", "th1s")})
    for s in (1.0, -1.0):
        c, cm = closed(d, s), closed(m, s)
        expect = c * np.array([1, -1, -1, -1, -1, 1])[:, None]
        np.testing.assert_allclose(cm, expect, rtol=1e-13, atol=1e-17)


@pytest.mark.parametrize("s", [1.0, -1.0])
def test_advancing_side_rolls_the_rotor_away(s):
    """Edgewise flight, no cyclic: the advancing side lifts more.  The advancing blade is on
    the right for s = +1 (counter-clockwise from above) so the rotor rolls left (CL < 0),
    and on the left for s = -1 (CL > 0); the drag of the disc is rearward (CH > 0)."""
    c = blade_coefficients(0.15, 0.0, 0.05, 0.0, 0.0, 0.4, -0.17, 0.0, 0.0, s, K)
    CT, CH, CY, CL, CM, CQ = c
    assert CT > 0 and CQ > 0 and CH > 0
    assert s * CL < 0
    assert CL == pytest.approx(-blade_coefficients(0.15, 0, 0.05, 0, 0, 0.4, -0.17, 0, 0, -s, K)[3])


# --------------------------------------------------------------------------- coaxial pair


def _random_flight(rng, n):
    return [
        rng.uniform(-10, 40, n),  # ur
        rng.uniform(-10, 10, n),  # vr
        rng.uniform(-15, 10, n),  # wr
        rng.uniform(-1, 1, n),  # p
        rng.uniform(-1, 1, n),  # q
        rng.uniform(-1, 1, n),  # r
        rng.uniform(-0.05, 0.05, n),  # dA
        rng.uniform(-0.05, 0.05, n),  # dB
        rng.uniform(0.3, 0.5, n),  # dC
        rng.uniform(-0.02, 0.02, n),  # dP
    ]


def test_coaxial_loads_float_and_torch_paths_agree():
    """The float path (simulator) and the batched float64 torch path (estimators, autograd)
    give the same loads, induced velocity and power to 1e-12."""
    n = 40
    cols = _random_flight(np.random.default_rng(19), n)
    tens = [torch.tensor(c, dtype=torch.float64) for c in cols]
    (tl, tv, tp) = coaxial_loads(*tens, RP, P.rho)
    t_all = np.stack([t.numpy() for t in (*tl, tv, tp)])
    f_all = np.empty_like(t_all)
    for i in range(n):
        loads, v_R, power = coaxial_loads(*(float(c[i]) for c in cols), RP, P.rho)
        f_all[:, i] = (*loads, v_R, power)
    size = np.abs(f_all).max(axis=1, keepdims=True)
    assert np.max(np.abs(t_all - f_all) / size) < 1e-12


def test_coaxial_mirror_symmetry_with_equal_hub_heights():
    """With both hubs at the same height the pair is mirror symmetric: flying the mirrored
    condition (v, p, r, dA, dP negated) gives (X, -Y, Z, -L, M, -N), same v_R and power."""
    rp = dataclasses.replace(RP, hub_z_upper=-0.05, hub_z_lower=-0.05)
    cols = _random_flight(np.random.default_rng(23), 30)
    for i in range(30):
        a = [float(c[i]) for c in cols]
        m = list(a)
        for j in (1, 3, 5, 6, 9):  # vr, p, r, dA, dP
            m[j] = -m[j]
        la, va, pa = coaxial_loads(*a, rp, P.rho)
        lm, vm, pm = coaxial_loads(*m, rp, P.rho)
        expect = np.array(la) * np.array([1, -1, 1, -1, 1, -1])
        np.testing.assert_allclose(lm, expect, rtol=1e-12, atol=1e-9)
        assert vm == pytest.approx(va, rel=1e-13)
        assert pm == pytest.approx(pa, rel=1e-12)


def test_coaxial_pair_cancels_side_force_and_yaw_in_symmetric_flight():
    """v = p = 0, dA = dP = 0: the lower rotor is the mirror image of the upper, so the side
    forces cancel and the torques balance (N = 0); the actual hub heights do not matter."""
    for ur, wr, q, dB in [(30.0, -10.0, 0.1, 0.02), (10.0, 2.0, -0.3, -0.03), (0.0, 0.0, 0.0, 0.0)]:
        (X, Y, Z, L, M, N), _, _ = coaxial_loads(
            ur, 0.0, wr, 0.0, q, 0.3, 0.0, dB, 0.4, 0.0, RP, P.rho
        )
        assert abs(Y) < 1e-12 * abs(Z)
        assert abs(N) < 1e-12 * abs(Z) * RP.radius


def test_hover_power_is_exactly_induced_plus_profile():
    """Hover: P = T v_R + rho A (Omega R)^3 sigma delta B4 (two rotors' profile power), and the
    momentum inflow of the single disc is v_R = sqrt(T / (2 rho A))."""
    (X, Y, Z, L, M, N), v_R, power = coaxial_loads(
        0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.4, 0.0, RP, P.rho
    )
    T = -Z
    assert T > 0
    assert v_R == pytest.approx(math.sqrt(T / (2 * P.rho * RP.disc_area)), rel=1e-13)
    p0 = P.rho * RP.disc_area * RP.tip_speed**3 * K.sd * K.B4
    assert power == pytest.approx(T * v_R + p0, rel=1e-12)
    for c in (X, Y, L, M, N):
        assert abs(c) < 1e-12 * T


# --------------------------------------------------------------------------- inflow


def _floored_residual(li, c0, c1, mu2, muz, floor=RP.vrs_min_inflow):
    d = max(math.sqrt(mu2 + (li - muz) ** 2), floor)
    return 2 * li * d + c1 * li - c0


C1 = 2 * K.A * K.B2  # what coaxial_loads passes: the blade-element thrust's inflow slope


@pytest.mark.parametrize("c1", [0.0, C1])
@pytest.mark.parametrize(
    "regime, mu_range, muz_range",
    [
        ("climb", (0.0, 0.05), (-0.2, -0.01)),
        ("hover", (0.0, 0.0), (0.0, 0.0)),
        ("forward", (0.05, 0.27), (-0.1, 0.05)),
    ],
)
def test_inflow_residual_is_round_off(regime, mu_range, muz_range, c1):
    """Newton converges: |2 li d + c1 li - c0| < 1e-12 for 300 random (c0, mu^2, mu_z)."""
    rng = np.random.default_rng([{"climb": 1, "hover": 2, "forward": 3}[regime], int(c1 > 0)])
    worst = 0.0
    for _ in range(300):
        c0 = rng.uniform(0.002, 0.06)
        mu2 = rng.uniform(*mu_range) ** 2
        muz = rng.uniform(*muz_range)
        li = solve_inflow(c0, c1, mu2, muz, RP.vrs_min_inflow, RP.newton_iterations)
        assert math.isfinite(li) and li > 0
        worst = max(worst, abs(_floored_residual(li, c0, c1, mu2, muz)))
    assert worst < 1e-12


@pytest.mark.parametrize("c1", [0.0, C1])
def test_inflow_hover_momentum(c1):
    """mu = mu_z = 0, thrust given (c1 = 0): lambda_i = sqrt(CT/2); with the blade-element
    coupling the root satisfies 2 li^2 = c0 - c1 li (the quadratic's positive root).  (At low
    thrust, lambda_i < vrs_min_inflow = 0.05, the vortex-ring floor binds even in hover.)"""
    for c0 in (0.02, CT_HOVER, 0.05):  # large enough that sqrt(mu^2 + lambda^2) > floor
        li = solve_inflow(c0, c1, 0.0, 0.0, RP.vrs_min_inflow, RP.newton_iterations)
        expect = (-c1 + math.sqrt(c1 * c1 + 8 * c0)) / 4
        assert li == pytest.approx(expect, rel=1e-14)
        if c1 == 0.0:
            assert li == pytest.approx(math.sqrt(c0 / 2), rel=1e-14)


def test_inflow_torch_matches_float_and_has_implicit_gradient():
    """The torch path gives the float result, and its gradient w.r.t. (c0, mu_z) is the
    implicit-function derivative (checked by gradcheck against finite differences)."""
    c0 = torch.tensor([0.01, 0.023, 0.04], dtype=torch.float64, requires_grad=True)
    mu2 = torch.tensor([0.0, 0.01, 0.03], dtype=torch.float64)
    muz = torch.tensor([-0.05, 0.0, -0.02], dtype=torch.float64, requires_grad=True)
    li = solve_inflow(c0, C1, mu2, muz, RP.vrs_min_inflow, RP.newton_iterations)
    for i in range(3):
        lf = solve_inflow(
            float(c0[i].detach()),
            C1,
            float(mu2[i]),
            float(muz[i].detach()),
            RP.vrs_min_inflow,
            RP.newton_iterations,
        )
        assert li[i].item() == pytest.approx(lf, rel=1e-13)
    assert torch.autograd.gradcheck(
        lambda a, b: solve_inflow(a, C1, mu2, b, RP.vrs_min_inflow, RP.newton_iterations),
        (c0, muz),
    )


@pytest.mark.parametrize("c1", [0.0, C1])
def test_inflow_vortex_ring_state_is_clipped(c1):
    """Vertical descent near the induced velocity (mu = 0, mu_z from 0.5 to 2.5 hover inflows
    for c1 = 2 A B2, 1.8 to 2.5 for c1 = 0, i.e. ~9 to ~47 m/s of descent at hover thrust).

    Momentum theory has no valid solution there: the net inflow lambda = li - mu_z would go
    through zero.  `solve_inflow` clips sqrt(mu^2 + lambda^2) at `vrs_min_inflow` (0.05), i.e.
    treats the disc as a sink of fixed mass flux: the result is finite, |lambda| < floor, and
    li solves the floored equation exactly, li = c0 / (2 floor + c1) (independent of mu_z).
    The unclipped momentum equation is then not satisfied (the clip changes the answer).
    """
    floor = RP.vrs_min_inflow
    c0_thrust = CT_HOVER
    ratios = np.linspace(0.5, 2.5, 11) if c1 else np.linspace(1.8, 2.5, 8)
    for r in ratios:
        muz = r * LAMBDA_HOVER
        c0 = c0_thrust + c1 * muz  # thrust CT_HOVER at lambda = 0, as coaxial_loads builds it
        li = solve_inflow(c0, c1, 0.0, muz, floor, RP.newton_iterations)
        assert math.isfinite(li)
        assert abs(li - muz) < floor, f"floor not active at mu_z = {r:.2f} lambda_h"
        assert li == pytest.approx(c0 / (2 * floor + c1), rel=1e-13)
        unclipped = 2 * li * abs(li - muz) + c1 * li - c0
        assert abs(unclipped) > 1e-5


@pytest.mark.parametrize(
    "c0, mu, muz",
    [
        (0.0178, 0.0045, 0.2593),  # 44.8 m/s descent, 0.8 m/s forward: inside the 45 m/s envelope
        (0.00933, 0.00138, 0.16),  # 27.6 m/s vertical descent at 40 % of the hover thrust
        (CT_HOVER, 0.0, 2.8 * LAMBDA_HOVER),  # windmill-brake state at hover thrust, 52 m/s
    ],
)
def test_inflow_converges_in_steep_descent_with_given_thrust(c0, mu, muz):
    """The floored momentum equation has a root (the windmill-brake branch, li < mu_z); the
    solver must return it, not a point of the Newton cycle."""
    li = solve_inflow(c0, 0.0, mu * mu, muz, RP.vrs_min_inflow, RP.newton_iterations)
    assert abs(_floored_residual(li, c0, 0.0, mu * mu, muz)) < 1e-12
