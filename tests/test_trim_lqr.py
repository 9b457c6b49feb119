"""Level-flight trim against the reference numbers of MODELING.md s.4, the open-loop
instability, the LQR design of s.6 and its gain rescheduling; the climb, turn and ramp trims of a
flight plan against their kinematics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from rotorwind.errors import TrimError
from rotorwind.flight.lqr import LQRConfig, StabilityAugmentation, lqr_gain
from rotorwind.paths import CONF_DIR
from rotorwind.vehicle.dynamics import (
    AnalyticLoads,
    VehicleModel,
    attitude_trig,
    rotation_body_to_ned,
)
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.trim import FlightCondition, trim_flight, trim_level

P = default_vehicle()
MODEL = VehicleModel(P, AnalyticLoads(P))
SPEEDS = (0.0, 10.0, 20.0, 30.0, 40.0)


@pytest.fixture(scope="module")
def trims():
    return {v: trim_level(MODEL, v) for v in SPEEDS}


@pytest.fixture(scope="module")
def lqr_cfg():
    with open(CONF_DIR / "controller" / "lqr.yaml") as fh:
        return LQRConfig.from_config(yaml.safe_load(fh), 30.0)


@pytest.fixture(scope="module")
def sas(trims, lqr_cfg):
    return StabilityAugmentation(MODEL, trims[30.0], lqr_cfg)


# --------------------------------------------------------------------------- trim


@pytest.mark.parametrize("speed", SPEEDS)
def test_trim_converges_level_and_symmetric(trims, speed):
    """|x_dot[0:9]| < 1e-8, level flight north at the speed, phi = 0 by symmetry."""
    tr = trims[speed]
    assert tr.residual_norm < 1e-8
    xd = MODEL.rhs(tr.state, tr.controls, (0.0, 0.0, 0.0))
    assert np.linalg.norm(xd[:9]) < 1e-8
    assert xd[9] == pytest.approx(speed, abs=1e-9)  # north
    assert abs(xd[10]) < 1e-9 and abs(xd[11]) < 1e-9  # no drift east, no climb
    assert abs(tr.state[3]) < 1e-9  # phi
    assert tr.aux["V"] == pytest.approx(max(speed, 1e-6), rel=1e-9)


def test_trim_at_30_mps_matches_the_reference_prototype(trims):
    """MODELING.md s.4 reference numbers (independent prototype) at 30 m/s."""
    tr = trims[30.0]
    dA, dB, dC, dP = (math.degrees(c) for c in tr.controls)
    assert math.degrees(tr.theta) == pytest.approx(-20.25, abs=0.05)
    assert dC == pytest.approx(23.65, abs=0.05)
    assert dB == pytest.approx(1.455, abs=0.01)
    assert dA == pytest.approx(-0.04, abs=0.01)
    assert tr.aux["v_R"] == pytest.approx(10.06, abs=0.02)
    assert tr.aux["k"] == pytest.approx(1.467, abs=0.005)
    assert tr.aux["gamma"] == pytest.approx(0.1736, abs=0.0005)
    assert tr.aux["power"] == pytest.approx(16.8e3, abs=100.0)


def test_hover_trim_matches_the_reference_prototype(trims):
    """Hover: collective 23.27 deg, v_R = 18.63 m/s; level, no cyclic or differential pitch
    (both rotors carry the same collective, their torques balance)."""
    tr = trims[0.0]
    dA, dB, dC, dP = (math.degrees(c) for c in tr.controls)
    assert dC == pytest.approx(23.27, abs=0.02)
    assert tr.aux["v_R"] == pytest.approx(18.63, abs=0.02)
    assert abs(tr.theta) < 1e-9 and abs(dA) < 1e-7 and abs(dB) < 1e-7 and abs(dP) < 1e-7


def test_trim_trends_with_speed(trims):
    """Nose-down attitude grows with speed; induced velocity falls; aft cyclic at speed
    (M_u < 0 of the rigid rotor, MODELING.md s.4)."""
    thetas = [trims[v].theta for v in SPEEDS]
    v_R = [trims[v].aux["v_R"] for v in SPEEDS]
    assert all(a > b for a, b in zip(thetas, thetas[1:], strict=False))
    assert all(a > b for a, b in zip(v_R, v_R[1:], strict=False))
    assert trims[30.0].controls[1] > 0 and trims[40.0].controls[1] > 0


# --------------------------------------------------------------------------- stability


def test_open_loop_eigenvalues(sas):
    """Nine-state linearisation at 30 m/s: +2.24 (pitch divergence), +0.51 (lateral) and 0
    (heading); the vehicle is open-loop unstable."""
    ev = sas.open_loop_eigenvalues()
    assert ev.shape == (9,)
    real = np.sort(ev.real)
    assert real[-1] == pytest.approx(2.24, abs=0.02)
    assert real[-2] == pytest.approx(0.51, abs=0.02)
    assert np.min(np.abs(ev)) < 1e-8
    assert np.sum(ev.real > 1e-8) == 2


def test_lqr_closed_loop_is_stable_with_a_fast_real_pole(sas):
    """All closed-loop eigenvalues real and negative, the fastest near -120 1/s."""
    ev = sas.closed_loop_eigenvalues()
    assert np.all(ev.real < 0)
    assert np.max(np.abs(ev.imag)) < 1e-6
    assert -140.0 < np.min(ev.real) < -100.0


def test_lqr_weights_follow_the_paper(lqr_cfg):
    """Q = diag(0, 1/V, 1/V, 1 x 6), R = I (paper Eqs. 13-17)."""
    assert lqr_cfg.q_diag == pytest.approx((0.0, 1 / 30, 1 / 30, 1, 1, 1, 1, 1, 1))
    assert lqr_cfg.r_diag == (1.0, 1.0, 1.0, 1.0)
    assert lqr_cfg.threshold == 0.10


@pytest.mark.parametrize(
    "a, b, q, r", [(0.0, 1.0, 4.0, 1.0), (2.0, 0.5, 3.0, 2.0), (-1.5, 2.0, 1.0, 0.1)]
)
def test_lqr_gain_scalar_closed_form(a, b, q, r):
    """x' = a x + b u: Riccati 2 a M - b^2 M^2 / R + Q = 0 gives K = (a + sqrt(a^2 + b^2 Q/R))/b
    (K = sqrt(Q/R) for a = 0, b = 1); the closed loop a - b K = -sqrt(a^2 + b^2 Q/R)."""
    K = lqr_gain(np.array([[a]]), np.array([[b]]), np.array([[q]]), np.array([[r]]))
    expect = (a + math.sqrt(a * a + b * b * q / r)) / b
    assert K.shape == (1, 1)
    assert K[0, 0] == pytest.approx(expect, rel=1e-12)
    if a == 0.0 and b == 1.0:
        assert K[0, 0] == pytest.approx(math.sqrt(q / r), rel=1e-12)
    assert a - b * K[0, 0] == pytest.approx(-math.sqrt(a * a + b * b * q / r), rel=1e-12)


def test_lqr_gain_is_optimal_on_the_vehicle(sas):
    """Gamma minimises the quadratic cost: J(K) = trace(P_K) with (A - B K)^T P + P (A - B K)
    + Q + K^T R K = 0 is larger for every perturbed stabilising gain (first-order optimality
    makes the increase quadratic in the perturbation)."""
    from scipy.linalg import solve_continuous_lyapunov

    A, B, Q, R = sas.A, sas.B, sas.Q, sas.R
    K = lqr_gain(A, B, Q, R)

    def cost(k):
        acl = A - B @ k
        assert np.max(np.linalg.eigvals(acl).real) < 0
        return np.trace(solve_continuous_lyapunov(acl.T, -(Q + k.T @ R @ k)))

    j0 = cost(K)
    rng = np.random.default_rng(0)
    for _ in range(10):
        d = rng.normal(size=K.shape)
        d *= 1e-3 * np.linalg.norm(K) / np.linalg.norm(d)
        j1, j2 = cost(K + d), cost(K - d)
        assert j1 > j0 and j2 > j0
        assert abs(j1 - j2) < 0.1 * (j1 + j2 - 2 * j0)  # no linear term: a minimum


# --------------------------------------------------------------------------- rescheduling


def test_sas_returns_trim_controls_at_trim(trims, lqr_cfg):
    tr = trims[30.0]
    s = StabilityAugmentation(MODEL, tr, lqr_cfg)
    assert s.refreshes == 0
    np.testing.assert_allclose(s(tr.state), tr.controls, atol=1e-14)
    assert s.refreshes == 0


def test_sas_small_drift_keeps_the_gain(trims, lqr_cfg):
    """A 5 % push (of V_f on w) is below the 10 % threshold: no refresh, linear law."""
    tr = trims[30.0]
    s = StabilityAugmentation(MODEL, tr, lqr_cfg)
    gain = s.gain.copy()
    x = list(tr.state)
    x[2] += 0.05 * tr.aux["Vf"]
    u = s(x)
    assert s.refreshes == 0
    np.testing.assert_allclose(s.gain, gain)
    dx = np.array(x[:9]) - np.array(tr.state[:9])
    np.testing.assert_allclose(u, np.array(tr.controls) - gain @ dx, rtol=1e-13)


@pytest.mark.parametrize(
    "index, amount",
    [
        (0, 0.11),  # u by 11 % of V_f
        (4, 0.11 * math.pi / 2),  # theta by 11 % of pi/2
        (7, 0.11 * 0.01),  # q by 11 % of 0.01 V_f / D (times V_f/D below)
    ],
)
def test_sas_reschedules_beyond_ten_percent_but_keeps_the_trim_reference(
    trims, lqr_cfg, index, amount
):
    """Beyond 10 % of a state's reference the gain is recomputed at the current state and
    controls (refreshes > 0), and the trim stays the reference: u = u_ref - Gamma_new dx."""
    tr = trims[30.0]
    vf = tr.aux["Vf"]
    s = StabilityAugmentation(MODEL, tr, lqr_cfg)
    gain0 = s.gain.copy()
    x = list(tr.state)
    x[index] += amount * (vf if index == 0 else vf / P.diameter if index == 7 else 1.0)
    u = s(x)
    assert s.refreshes == 1
    np.testing.assert_array_equal(s.x_ref, np.asarray(tr.state[:9]))
    np.testing.assert_array_equal(s.u_ref, np.asarray(tr.controls))
    np.testing.assert_allclose(s.x_lin, x[:9])
    assert np.max(np.abs(s.gain - gain0)) > 1e-6 * np.max(np.abs(gain0))
    dx = np.array(x[:9]) - np.array(tr.state[:9])
    np.testing.assert_allclose(u, np.array(tr.controls) - s.gain @ dx, rtol=1e-12, atol=1e-15)
    # the same state again does not refresh a second time
    s(x)
    assert s.refreshes == 1


# --------------------------------------------------------------------------- trims of a plan


def _ned_kinematics(trim):
    """From the trimmed state and its derivative, independently of the trim's own residual:
    NED velocity, NED acceleration R (v_dot + omega x v), Euler rates, angular accelerations."""
    x = trim.state
    xd = np.asarray(MODEL.rhs(x, trim.controls, WIND))
    R = np.array(rotation_body_to_ned(attitude_trig(*x[3:6])))
    v, w = np.array(x[0:3]), np.array(x[6:9])
    return R @ v, R @ (xd[0:3] + np.cross(w, v)), xd[3:6], xd[6:9]


WIND = (1.0, 1.0, -1.0)  # m/s, case 3's mean wind: the trims must hold in it


def test_level_flight_condition_is_the_level_trim(trims):
    """trim_flight at (30 m/s, north, level) solves trim_level's problem: same numbers."""
    a, b = trims[30.0], trim_flight(MODEL, FlightCondition(30.0))
    assert np.max(np.abs(np.subtract(a.state, b.state))) < 1e-12  # measured 0.0
    assert np.max(np.abs(np.subtract(a.controls, b.controls))) < 1e-12


def test_climb_trim_climbs_at_its_rate_with_zero_accelerations():
    tr = trim_flight(MODEL, FlightCondition(30.0, 0.0, 3.0), wind=WIND)
    v_ned, a_ned, euler_rates, ang_acc = _ned_kinematics(tr)
    assert tr.residual_norm < 1e-8
    assert np.linalg.norm(tr.state[:3]) == pytest.approx(30.0, abs=1e-12)
    assert -v_ned[2] == pytest.approx(3.0, abs=1e-12)  # climb rate
    assert abs(v_ned[1]) < 1e-12  # track north
    assert np.max(np.abs(a_ned)) < 1e-8  # steady: measured ~1e-15
    assert np.max(np.abs(euler_rates)) < 1e-12 and np.max(np.abs(ang_acc)) < 1e-8
    # climbing takes power: more collective than level flight at the same speed
    assert tr.controls[2] > trim_flight(MODEL, FlightCondition(30.0), wind=WIND).controls[2]


@pytest.mark.parametrize("heading_deg", [0.0, 57.3])
def test_turn_trim_is_a_coordinated_circle(heading_deg):
    """25 m/s, 6 deg/s: the NED acceleration is the centripetal V omega, perpendicular to the
    track (which is the heading), the heading turns at omega, phi and theta hold, and the bank
    carries the centripetal force: tan(phi) ~ V omega / g (small pitch/sideslip corrections)."""
    omega, psi = math.radians(6.0), math.radians(heading_deg)
    tr = trim_flight(MODEL, FlightCondition(25.0, psi, 0.0, omega), wind=WIND)
    v_ned, a_ned, euler_rates, ang_acc = _ned_kinematics(tr)
    assert tr.residual_norm < 1e-8
    track = np.array([math.cos(psi), math.sin(psi), 0.0])
    centre = np.array([-math.sin(psi), math.cos(psi), 0.0])  # a right turn: east of north
    assert np.max(np.abs(v_ned - 25.0 * track)) < 1e-12
    assert np.max(np.abs(a_ned - 25.0 * omega * centre)) < 1e-8  # centripetal, 2.62 m/s^2
    assert np.max(np.abs(euler_rates - [0.0, 0.0, omega])) < 1e-12
    assert np.max(np.abs(ang_acc)) < 1e-8
    assert math.degrees(tr.state[3]) == pytest.approx(
        math.degrees(math.atan(25.0 * omega / 9.81)), abs=1.0
    )  # measured 14.4 deg against 14.9 deg


def test_accelerating_trim_accelerates_along_the_track():
    tr = trim_flight(MODEL, FlightCondition(22.0, 0.0, 0.0, 0.0, -1.0), wind=WIND)
    _, a_ned, _, ang_acc = _ned_kinematics(tr)
    assert np.max(np.abs(a_ned - [-1.0, 0.0, 0.0])) < 1e-8
    assert np.max(np.abs(ang_acc)) < 1e-8
    # decelerating pitches up against the level trim at the same speed
    assert tr.theta > trim_flight(MODEL, FlightCondition(22.0), wind=WIND).theta + math.radians(3)


def test_climb_faster_than_the_speed_is_a_trim_error():
    with pytest.raises(TrimError, match="climb rate"):
        trim_flight(MODEL, FlightCondition(3.0, 0.0, 3.0))
