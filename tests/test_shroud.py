"""Shroud/fuselage stand-in (MODELING.md s.4): wind-frame closed forms, the wind-to-body
rotation, the velocity parameter k and the independence of sideslip."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from rotorwind.vehicle.aero import flow, to_body, velocity_parameter
from rotorwind.vehicle.params import default_vehicle
from rotorwind.vehicle.shroud import rate_coefficients, shroud_loads, wind_coefficients

P = default_vehicle()
SH = P.shroud


def modeling_coefficients(alpha, k):
    """MODELING.md s.4 table, typed from the text with the shipped (assumed) values."""
    D, R = 1.9, 0.55
    S = math.pi * D**2 / 4
    Ad = math.pi * R**2
    k_chi, f_x, f_z, h_m, K_M = 0.15, 0.25, 0.30, 0.10, 0.05
    ca, sa = np.cos(alpha), np.sin(alpha)
    e = 1 / (1 + k**2 * ca**2)
    cx_m = -2 * k_chi * (Ad / S) * k * ca * e
    cx_d = -(f_x / S) * k**2 * e * ca
    cz_d = -(f_z / S) * k**2 * e * sa
    cm_w = -cx_m * (h_m / D) + K_M * k**2 * e * sa * ca
    return cx_m + cx_d, cz_d, cm_w


def test_reference_geometry():
    """S = pi D^2/4 = 2.835 m^2 and A_d/S = 0.335 (MODELING.md s.2, s.4)."""
    assert P.area == pytest.approx(2.835, abs=5e-4)
    assert P.rotor.disc_area / P.area == pytest.approx(0.335, abs=5e-4)


def test_wind_coefficients_match_the_closed_forms():
    """Cx, Cz, Cm over the networks' box alpha in (-90, 90) deg, k in (0, 2), to 1e-14;
    Cy, Cl, Cn are exactly zero (axial symmetry)."""
    rng = np.random.default_rng(0)
    alpha = rng.uniform(-math.pi / 2, math.pi / 2, 500)
    k = rng.uniform(0.0, 2.0, 500)
    got = wind_coefficients(torch.from_numpy(alpha), torch.from_numpy(k), P)
    cx, cy, cz, cl, cm, cn = (np.broadcast_to(c.numpy(), alpha.shape) for c in got)
    ex, ez, em = modeling_coefficients(alpha, k)
    for got, want in ((cx, ex), (cz, ez), (cm, em)):
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
    for zero in (cy, cl, cn):
        assert np.all(np.asarray(zero) == 0.0)


def test_wind_coefficients_torch_and_float_agree():
    alpha = torch.linspace(-1.5, 1.5, 31, dtype=torch.float64)
    k = torch.linspace(0.01, 2.0, 31, dtype=torch.float64)
    t = torch.stack(torch.broadcast_tensors(*wind_coefficients(alpha, k, P)), -1).numpy()
    for i in range(31):
        f = wind_coefficients(float(alpha[i]), float(k[i]), P)
        np.testing.assert_allclose(t[i], f, rtol=1e-14, atol=1e-16)
        assert f[1] == f[3] == f[5] == 0.0


def test_physical_signs_of_the_stand_in():
    """Edgewise flight (alpha = 0): drag (Cx < 0), no axial force, ram drag at the lip gives
    nose-up Cm = -Cx_m h/D > 0.  Axial descent-like flow (alpha > 0): Cz < 0 opposes it, and
    the Munk term is destabilising: dCm/dalpha > 0 near the trim alpha = -20 deg."""
    cx, _, cz, _, cm, _ = wind_coefficients(0.0, 1.5, P)
    assert cx < 0 and cz == 0.0 and cm > 0
    assert wind_coefficients(0.5, 1.0, P)[2] < 0
    a0, h = math.radians(-20.0), 1e-6
    dcm = (wind_coefficients(a0 + h, 1.467, P)[4] - wind_coefficients(a0 - h, 1.467, P)[4]) / (
        2 * h
    )
    assert dcm > 0


def test_velocity_parameter_identity():
    """k = V/|v_R - V sin alpha|, V_f^2 = V^2 cos^2 alpha + (v_R - w_r)^2, and with
    e = 1/(1 + k^2 cos^2 alpha) the identity (V/V_f)^2 = k^2 e holds."""
    rng = np.random.default_rng(1)
    for _ in range(200):
        V = rng.uniform(0.5, 45.0)
        alpha = rng.uniform(-1.5, 1.5)
        v_R = rng.uniform(5.0, 20.0)
        wr = V * math.sin(alpha)
        if abs(v_R - wr) < 0.1:
            continue
        k, vf = velocity_parameter(V, wr, v_R)
        assert k == pytest.approx(V / abs(v_R - V * math.sin(alpha)), rel=1e-13)
        assert vf**2 == pytest.approx(V**2 * math.cos(alpha) ** 2 + (v_R - wr) ** 2, rel=1e-12)
        e = 1 / (1 + k**2 * math.cos(alpha) ** 2)
        assert (V / vf) ** 2 == pytest.approx(k**2 * e, rel=1e-12)
        assert vf >= v_R - wr - 1e-12


def test_velocity_parameter_stays_finite_at_hover_and_at_v_R_equal_w_r():
    k, vf = velocity_parameter(1e-6, 0.0, 18.6)
    assert k == pytest.approx(1e-6 / 18.6) and vf == pytest.approx(18.6)
    k, vf = velocity_parameter(12.0, 12.0, 12.0)  # through-flow zero: floored at 1e-3 m/s
    assert math.isfinite(k) and math.isfinite(vf) and vf > 0


def _flow(beta_h, vh=30.0, wr=-10.0):
    return flow(vh * math.cos(beta_h), vh * math.sin(beta_h), wr)


def test_flow_angles():
    f = flow(20.0, 20.0, -10.0)
    assert f.V == pytest.approx(math.sqrt(900.0), rel=1e-12)
    assert f.alpha == pytest.approx(math.atan2(-10.0, math.sqrt(800.0)), rel=1e-12)
    assert f.cos_b == pytest.approx(math.sqrt(0.5)) and f.sin_b == pytest.approx(math.sqrt(0.5))


def test_to_body_rotation():
    """Rotation by beta_h about z: |F| and |M| are frame invariant, Cz and Cn untouched,
    beta_h = 0 is the identity and beta_h = 90 deg maps Cx_w to Cy and Cm_w to -Cl."""
    rng = np.random.default_rng(2)
    for _ in range(100):
        c = tuple(rng.normal(size=6))
        f = _flow(rng.uniform(-math.pi, math.pi))
        b = to_body(*c, f)
        assert np.linalg.norm(b[:3]) == pytest.approx(np.linalg.norm(c[:3]), rel=1e-12)
        assert np.linalg.norm(b[3:]) == pytest.approx(np.linalg.norm(c[3:]), rel=1e-12)
        assert b[2] == c[2] and b[5] == c[5]
    c = (-0.3, 0.0, -0.1, 0.0, 0.05, 0.0)
    np.testing.assert_allclose(to_body(*c, _flow(0.0)), c, atol=1e-15)
    b = to_body(*c, _flow(math.pi / 2))
    np.testing.assert_allclose(b, (0.0, -0.3, -0.1, -0.05, 0.0, 0.0), atol=1e-12)
    # MODELING.md: Cx = Cx_w cos b, Cy = Cx_w sin b, Cl = -Cm_w sin b, Cm = Cm_w cos b.
    beta = 0.7
    b = to_body(*c, _flow(beta))
    expect = (-0.3 * math.cos(beta), -0.3 * math.sin(beta), -0.1, -0.05 * math.sin(beta))
    np.testing.assert_allclose(b[:4], expect, rtol=1e-12)
    assert b[4] == pytest.approx(0.05 * math.cos(beta), rel=1e-12)


def test_shroud_loads_do_not_depend_on_sideslip():
    """Same horizontal airspeed from any direction: |F|, Z and |M| unchanged (zero rates)."""
    ref, k0, vf0 = shroud_loads(_flow(0.0), -10.0, 0.0, 0.0, 0.0, 10.06, P)
    for beta in np.linspace(-math.pi, math.pi, 13):
        loads, k, vf = shroud_loads(_flow(beta), -10.0, 0.0, 0.0, 0.0, 10.06, P)
        assert k == pytest.approx(k0, rel=1e-12) and vf == pytest.approx(vf0, rel=1e-12)
        assert np.linalg.norm(loads[:3]) == pytest.approx(np.linalg.norm(ref[:3]), rel=1e-12)
        assert np.linalg.norm(loads[3:]) == pytest.approx(np.linalg.norm(ref[3:]), rel=1e-12)
        assert loads[2] == pytest.approx(ref[2], rel=1e-12)
        assert loads[5] == pytest.approx(0.0, abs=1e-12)
    # and the force turns with the flow: at beta = 90 deg the drag is a side force
    side, _, _ = shroud_loads(_flow(math.pi / 2), -10.0, 0.0, 0.0, 0.0, 10.06, P)
    assert side[1] == pytest.approx(ref[0], rel=1e-9) and abs(side[0]) < 1e-9 * abs(ref[0])


def test_shroud_loads_dimensional_scaling_and_rate_damping():
    """Forces are C 1/2 rho V_f^2 S, moments C 1/2 rho V_f^2 S D, and the rate terms add
    Cl_p p D/(2 V_f) etc. (damping: opposite in sign to the rate)."""
    f = _flow(0.0)
    v_R = 10.06
    base, k, vf = shroud_loads(f, -10.0, 0.0, 0.0, 0.0, v_R, P)
    qs = 0.5 * P.rho * vf**2 * P.area
    c = wind_coefficients(f.alpha, k, P)
    np.testing.assert_allclose(base[:3], np.array(c[:3]) * qs, rtol=1e-13, atol=1e-12)
    assert base[4] == pytest.approx(c[4] * qs * P.diameter, rel=1e-13)
    p, q, r = 0.3, -0.2, 0.5
    rated, _, _ = shroud_loads(f, -10.0, p, q, r, v_R, P)
    scale = P.diameter / (2 * vf)
    dl, dm, dn = (rated[i] - base[i] for i in (3, 4, 5))
    qsd = qs * P.diameter
    assert dl == pytest.approx(SH.Cl_p * p * scale * qsd, rel=1e-12)
    assert dm == pytest.approx(SH.Cm_q * q * scale * qsd, rel=1e-12)
    assert dn == pytest.approx(SH.Cn_r * r * scale * qsd, rel=1e-12)
    assert dl * p < 0 and dm * q < 0 and dn * r < 0
    assert rate_coefficients(1.0, 1.0, 1.0, P) == (SH.Cl_p, SH.Cm_q, SH.Cn_r)


def test_hover_shroud_loads_are_finite_and_tiny():
    """At hover (V -> 0, k -> 0) the rates are normalised by V_f = v_R > 0: finite damping,
    and the flow-dependent loads vanish."""
    f = flow(0.0, 0.0, 0.0)
    loads, k, vf = shroud_loads(f, 0.0, 0.1, 0.1, 0.1, 18.63, P)
    assert vf == pytest.approx(18.63, rel=1e-9) and k < 1e-6
    assert all(math.isfinite(v) for v in loads)
    assert max(abs(v) for v in loads[:3]) < 1e-3
