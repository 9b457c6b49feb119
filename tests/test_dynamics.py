"""Rigid-body 6-DOF equations (paper Eqs. 1, MODELING.md s.1) with stub and analytic loads:
gravity, Coriolis and Euler terms, kinematics, the wind rotation, the float/torch back-ends,
autograd Jacobians and the hover power."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rotorwind.vehicle.dynamics import (
    AnalyticLoads,
    VehicleModel,
    attitude_trig,
    rotation_body_to_ned,
)
from rotorwind.vehicle.linear import Linearisation, batched_jacobian, linearise_fd
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.rotor import BladeConstants
from rotorwind.vehicle.trim import trim_level

G = 9.81
P = default_vehicle()
MODEL = VehicleModel(P, AnalyticLoads(P))


class StubLoads:
    """Constant body loads (X, Y, Z, L, M, N); records the air-relative velocity it is given."""

    def __init__(self, loads=(0.0,) * 6):
        self.value = tuple(loads)
        self.seen = None

    def __call__(self, ur, vr, wr, p, q, r, dA, dB, dC, dP):
        self.seen = (ur, vr, wr)
        return self.value, {"V": (ur * ur + vr * vr + wr * wr) ** 0.5}


def euler_321(phi, theta, psi):
    """R_ib = Rz(psi) Ry(theta) Rx(phi), built from elementary rotations (body -> NED)."""
    cf, sf, ct, st, cp, sp = (
        math.cos(phi),
        math.sin(phi),
        math.cos(theta),
        math.sin(theta),
        math.cos(psi),
        math.sin(psi),
    )
    rx = np.array([[1, 0, 0], [0, cf, -sf], [0, sf, cf]])
    ry = np.array([[ct, 0, st], [0, 1, 0], [-st, 0, ct]])
    rz = np.array([[cp, -sp, 0], [sp, cp, 0], [0, 0, 1]])
    return rz @ ry @ rx


def random_state(rng):
    return (
        rng.uniform(-5, 35),
        rng.uniform(-5, 5),
        rng.uniform(-12, 5),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-0.6, 0.6),
        rng.uniform(-3, 3),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-100, 100),
        rng.uniform(-100, 100),
        rng.uniform(-150, -50),
    )


@pytest.fixture(scope="module")
def trim30():
    return trim_level(MODEL, 30.0)


@pytest.fixture(scope="module")
def trim0():
    return trim_level(MODEL, 0.0)


# --------------------------------------------------------------------------- Eqs. (1)


def test_gravity_only_at_rest():
    """Zero loads, zero velocity and rates: u_dot = -g sin(theta), v_dot = g cos(theta)
    sin(phi), w_dot = g cos(theta) cos(phi); no angular acceleration, no accelerometer output."""
    model = VehicleModel(P, StubLoads())
    for phi, theta in [(0.0, 0.0), (0.3, -0.2), (-0.7, 0.5), (0.0, math.radians(-20.25))]:
        x = (0.0, 0.0, 0.0, phi, theta, 0.4, 0.0, 0.0, 0.0, 0.0, 0.0, -100.0)
        xd, acc, _ = model.evaluate(x, (0.0,) * 4, (0.0, 0.0, 0.0))
        assert xd[0] == pytest.approx(-G * math.sin(theta), abs=1e-15)
        assert xd[1] == pytest.approx(G * math.cos(theta) * math.sin(phi), abs=1e-15)
        assert xd[2] == pytest.approx(G * math.cos(theta) * math.cos(phi), abs=1e-15)
        assert xd[3:12] == pytest.approx((0.0,) * 9, abs=1e-15)
        assert acc == (0.0, 0.0, 0.0)
        # |gravity| in body axes is g
        assert math.hypot(*xd[:3]) == pytest.approx(G, rel=1e-14)


def test_full_rigid_body_equations_with_stub_loads():
    """Eqs. (1) with I_xz = 0, typed independently: translational (specific force + gravity
    - omega x v), Euler's equations, Euler-angle kinematics and NED position rates."""
    rng = np.random.default_rng(0)
    Ix, Iy, Iz = P.inertia
    m = P.mass
    for _ in range(50):
        F = tuple(rng.normal(scale=[200, 200, 800, 20, 20, 20]))
        model = VehicleModel(P, StubLoads(F))
        x = random_state(rng)
        u, v, w, phi, th, psi, p, q, r = x[:9]
        xd, acc, _ = model.evaluate(x, (0.0,) * 4, (0.0, 0.0, 0.0))
        X, Y, Z, L, M, N = F
        sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(th), math.cos(th)
        want = [
            X / m - G * st + r * v - q * w,
            Y / m + G * ct * sf + p * w - r * u,
            Z / m + G * ct * cf + q * u - p * v,
            p + q * sf * math.tan(th) + r * cf * math.tan(th),
            q * cf - r * sf,
            (q * sf + r * cf) / ct,
            (L + (Iy - Iz) * q * r) / Ix,
            (M + (Iz - Ix) * p * r) / Iy,
            (N + (Ix - Iy) * p * q) / Iz,
            *(euler_321(phi, th, psi) @ np.array([u, v, w])),
        ]
        np.testing.assert_allclose(xd, want, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(acc, np.array(F[:3]) / m, rtol=1e-15)


def test_rotation_matrix_is_a_proper_rotation():
    """R_ib equals Rz(psi) Ry(theta) Rx(phi), is orthonormal with det +1, and maps body x to
    the heading in the horizontal plane when level."""
    rng = np.random.default_rng(1)
    for _ in range(100):
        e = rng.uniform([-math.pi, -1.5, -math.pi], [math.pi, 1.5, math.pi])
        R = np.array(rotation_body_to_ned(attitude_trig(*e)))
        np.testing.assert_allclose(R, euler_321(*e), atol=1e-15)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    R = np.array(rotation_body_to_ned(attitude_trig(0.0, 0.0, 0.3)))
    np.testing.assert_allclose(R[:, 0], (math.cos(0.3), math.sin(0.3), 0.0), atol=1e-15)


def test_euler_kinematics_match_the_rotation_matrix_derivative():
    """The Euler-angle rates of the model make R_ib(t) move as dR/dt = R [omega]x, with
    omega = (p, q, r) the body rates (central differences along the angle rates)."""
    model = VehicleModel(P, StubLoads())
    rng = np.random.default_rng(2)
    for _ in range(30):
        x = random_state(rng)
        e = np.array(x[3:6])
        p, q, r = x[6:9]
        edot = np.array(model.rhs(x, (0.0,) * 4, (0.0, 0.0, 0.0))[3:6])
        h = 1e-6
        Rdot = (euler_321(*(e + h * edot)) - euler_321(*(e - h * edot))) / (2 * h)
        skew = np.array([[0, -r, q], [r, 0, -p], [-q, p, 0]])
        np.testing.assert_allclose(Rdot, euler_321(*e) @ skew, atol=1e-8)


def test_wind_enters_as_v_minus_R_bi_w():
    """The load model sees v_rel = v - R_ib^T w for any attitude and wind."""
    loads = StubLoads()
    model = VehicleModel(P, loads)
    rng = np.random.default_rng(3)
    for _ in range(30):
        x = random_state(rng)
        w = rng.uniform(-5, 5, 3)
        model.evaluate(x, (0.0,) * 4, tuple(w))
        R = euler_321(*x[3:6])
        np.testing.assert_allclose(loads.seen, np.array(x[:3]) - R.T @ w, atol=1e-13)


def test_wind_equal_to_ground_velocity_gives_still_air(trim30, trim0):
    """A uniform wind equal to the vehicle's NED velocity: zero airspeed (V ~ 1e-6, the
    regularisation of flow()), the loads of hover in still air at the same attitude."""
    x = list(trim30.state)
    R = euler_321(*x[3:6])
    w = tuple(R @ np.array(x[:3]))
    xd, acc, aux = MODEL.evaluate(tuple(x), trim30.controls, w)
    assert aux["V"] < 2e-6
    x_hover = list(x)
    x_hover[:3] = [0.0, 0.0, 0.0]
    xd_h, acc_h, aux_h = MODEL.evaluate(tuple(x_hover), trim30.controls, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(acc, acc_h, rtol=1e-9, atol=1e-9)
    assert aux["v_R"] == pytest.approx(aux_h["v_R"], rel=1e-9)


# --------------------------------------------------------------------------- back-ends


def test_float_and_batched_torch_paths_agree(trim30):
    """A (5, 12) batch of states near trim through the torch path equals 5 float calls:
    state rates, specific force and aux, to 1e-12 relative."""
    rng = np.random.default_rng(4)
    xs = np.array(trim30.state) + rng.normal(
        scale=[2, 2, 2, 0.1, 0.1, 0.3, 0.2, 0.2, 0.2, 5, 5, 5], size=(5, 12)
    )
    us = np.array(trim30.controls) + rng.normal(scale=0.02, size=(5, 4))
    ws = rng.normal(scale=2.0, size=(5, 3))
    t = [torch.tensor(a, dtype=torch.float64) for a in (xs, us, ws)]
    xd_t, acc_t, aux_t = MODEL.evaluate(*t)
    assert xd_t.shape == (5, 12) and acc_t.shape == (5, 3)
    for i in range(5):
        xd, acc, aux = MODEL.evaluate(tuple(xs[i]), tuple(us[i]), tuple(ws[i]))
        scale = np.maximum(np.abs(xd), 1.0)
        assert np.max(np.abs(xd_t[i].numpy() - xd) / scale) < 1e-12
        np.testing.assert_allclose(acc_t[i].numpy(), acc, rtol=1e-12, atol=1e-12)
        for key in ("v_R", "k", "alpha", "V", "Vf", "power", "gamma"):
            assert aux_t[key][i].item() == pytest.approx(aux[key], rel=1e-12), key


def test_specific_force_gradcheck_wrt_wind(trim30):
    """Autograd of the accelerometer model w.r.t. the wind (what the VT integrates) agrees
    with finite differences, with the analytic loads (inflow Newton solve included)."""
    x = torch.tensor(trim30.state, dtype=torch.float64)
    u = torch.tensor(trim30.controls, dtype=torch.float64)
    w = torch.tensor([0.5, -0.3, -1.0], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda ww: MODEL.specific_force(x, u, ww), (w,))
    xb = x.expand(4, 12).clone()
    wb = torch.tensor(np.random.default_rng(5).normal(size=(4, 3)), requires_grad=True)
    assert torch.autograd.gradcheck(lambda ww: MODEL.specific_force(xb, u.expand(4, 4), ww), (wb,))


def linearise(model, x, u, w=(0.0, 0.0, 0.0)) -> Linearisation:
    """A, B, H by batched_jacobian (the EKF's reverse-mode Jacobian) on the float64 torch path."""
    args = [torch.as_tensor(np.asarray(v, dtype=np.float64)) for v in (x, u, w)]
    f0, (A, B, H) = batched_jacobian(model.rhs, args, 12)
    return Linearisation(A.numpy(), B.numpy(), H.numpy(), f0.numpy())


def test_autograd_linearisation_equals_central_differences(trim30):
    """batched_jacobian (reverse mode) and linearise_fd agree to 1e-6 relative."""
    w = (0.5, 0.2, -1.0)
    a = linearise(MODEL, trim30.state, trim30.controls, w)
    b = linearise_fd(MODEL, trim30.state, trim30.controls, w)
    for name in ("A", "B", "H", "f0"):
        ga, gb = getattr(a, name), getattr(b, name)
        assert ga.shape == gb.shape
        rel = np.linalg.norm(ga - gb) / np.linalg.norm(gb)
        assert rel < 1e-6, (name, rel)
    # No dependence on position; with a wind, the heading matters (R_bi w), in still air not.
    assert np.all(a.A[:, [9, 10, 11]] == 0.0)
    assert np.max(np.abs(a.A[:9, 5])) > 1e-3
    still = linearise(MODEL, trim30.state, trim30.controls)
    assert np.all(still.A[:9, 5] == 0.0)


def test_linearisation_signs_of_the_instability(trim30):
    """MODELING.md s.4: Munk moment M_w > 0 (pitch divergence), L_v > 0 (lateral), M_u < 0."""
    A = linearise(MODEL, trim30.state, trim30.controls).A
    assert A[7, 2] > 0 and A[6, 1] > 0 and A[7, 0] < 0


def test_hover_power_is_induced_plus_profile(trim0):
    """Trimmed hover: shaft power within 5 % of the ideal momentum power T sqrt(T/(2 rho A))
    (inflow independent, T = weight) plus the profile power rho A (Omega R)^3 sigma delta B4
    of the two rotors computed from the blade constants."""
    rp = P.rotor
    T = P.mass * G
    ideal = T * math.sqrt(T / (2 * P.rho * rp.disc_area))
    k = BladeConstants.of(rp)
    profile = P.rho * rp.disc_area * rp.tip_speed**3 * k.sd * k.B4
    power = trim0.aux["power"]
    assert power == pytest.approx(ideal + profile, rel=0.05)
    assert 15e3 < power < 18e3  # "about 16 kW" (MODELING.md s.2)
