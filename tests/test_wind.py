"""Wind components: closed forms (steady, step, Eq. 36, 1-cosine gust, ramp, shear), Dryden
statistics and spectrum, determinism, config errors."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from omegaconf import OmegaConf
from scipy import integrate, signal

from rotorwind.errors import ConfigError
from rotorwind.flight.wind import (
    FROZEN_TURBULENCE_MIN_AIRSPEED_MPS,
    FT,
    CompositeWind,
    DrydenTurbulence,
    OneMinusCosineGust,
    RampWind,
    ShearWind,
    SinusoidWind,
    SteadyWind,
    StepWind,
    build_wind,
    mil_low_altitude,
)

V = 30.0  # m/s, the paper's airspeed
H = 100.0  # m, the paper's altitude
# Distinct sigma and L per axis so that an axis mix-up shows in the statistics.
SIGMA = (0.2, 0.05, 0.1)
SCALE = (100.0, 150.0, 80.0)
# Long record for the statistics: the u axis decorrelates over ~L/V = 3.3 s, so 20000 s holds
# ~3000 correlation times and the sigma estimate scatters by ~1 % (2000 s would give ~3 %).
FS = 20.0  # Hz
T_LONG = 20000.0  # s


def grid(duration: float, fs: float) -> np.ndarray:
    return np.arange(int(round(duration * fs))) / fs


@pytest.fixture(scope="module")
def dryden() -> DrydenTurbulence:
    return DrydenTurbulence(SIGMA, SCALE, V)


@pytest.fixture(scope="module")
def long_record(dryden) -> np.ndarray:
    return dryden.sample(grid(T_LONG, FS), np.random.default_rng(20240607))


# --------------------------------------------------------------------------- deterministic parts


def test_steady_is_constant():
    t = np.linspace(-1.0, 10.0, 23)
    out = SteadyWind((1.0, -2.0, 0.5)).sample(t, np.random.default_rng(0))
    assert out.shape == (23, 3)
    np.testing.assert_array_equal(out, np.tile([1.0, -2.0, 0.5], (23, 1)))


def test_step_switches_at_t0():
    t = np.array([0.0, 4.99, 5.0, 5.01, 20.0])
    out = StepWind(5.0, (0.0, 0.0, -1.0)).sample(t, np.random.default_rng(0))
    np.testing.assert_array_equal(out[:, 2], [0.0, 0.0, -1.0, -1.0, -1.0])
    np.testing.assert_array_equal(out[:, :2], 0.0)


def test_sinusoid_is_eq36():
    t = np.linspace(0.0, 50.0, 501)
    out = SinusoidWind.paper_case4().sample(t, np.random.default_rng(0))
    s = np.sin(2.0 * math.pi * t / 50.0)
    np.testing.assert_allclose(out[:, 0], 2.0 * s**2, atol=1e-15)
    np.testing.assert_allclose(out[:, 2], -s, atol=1e-15)
    assert out[0, 1] == 0.0  # t = 0: the v-step of Eq. (36) holds for t > 0
    np.testing.assert_array_equal(out[1:, 1], 0.5)
    # quarter period: ug peaks at Au, wg at Aw (an updraft)
    q = SinusoidWind(50.0, (2.0, 0.5, -1.0)).sample(np.array([12.5]), None)
    np.testing.assert_allclose(q, [[2.0, 0.5, -1.0]], atol=1e-15)


def test_deterministic_parts_draw_nothing():
    rng = np.random.default_rng(3)
    t = np.linspace(0.0, 1.0, 11)
    for part in (SteadyWind((1, 2, 3)), StepWind(0.5, (1, 0, 0)), SinusoidWind(2.0, (1, 1, 1))):
        part.sample(t, rng)
    assert rng.standard_normal() == np.random.default_rng(3).standard_normal()


# --------------------------------------------------------------------------- Dryden


def test_psd_integrates_to_sigma_squared(dryden):
    for axis in range(3):
        val, _ = integrate.quad(lambda w, a=axis: dryden.psd(np.array([w]))[0, a], 0.0, np.inf)
        assert val == pytest.approx(SIGMA[axis] ** 2, rel=1e-6)


def test_realised_sigma_within_5_percent(long_record):
    realised = long_record.std(axis=0)
    np.testing.assert_allclose(realised / np.array(SIGMA), 1.0, atol=0.05)
    # zero mean in expectation: |mean| well inside a few standard errors (~0.02 sigma here)
    assert np.all(np.abs(long_record.mean(axis=0)) < 0.1 * np.array(SIGMA))


@pytest.mark.parametrize("band_hz", [(0.02, 0.2), (0.2, 2.0)])
def test_welch_matches_analytic_psd(dryden, long_record, band_hz):
    """Band-averaged Welch/analytic ratio within 15 % around (0.02-0.2 Hz) and above the
    corner frequencies V/(2 pi L) ~ 0.03-0.06 Hz. Welch gives a one-sided PSD per Hz:
    Phi(omega) = P(f) / (2 pi)."""
    f, p = signal.welch(long_record, fs=FS, nperseg=4096, axis=0)
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    ratio = (p[band] / (2.0 * math.pi) / dryden.psd(2.0 * math.pi * f[band])).mean(axis=0)
    np.testing.assert_allclose(ratio, 1.0, atol=0.15)


def test_zoh_variance_at_coarse_step():
    """Exact ZOH with input variance pi/dt: the u-axis variance is (2 tau/dt) tanh(dt/(2 tau))
    sigma^2, here with dt = tau (0.924), a check of the discretisation beyond dt << tau."""
    turb = DrydenTurbulence((1.0, 0.0, 0.0), (30.0, 1.0, 1.0), 30.0)  # tau = 1 s
    y = turb.sample(np.arange(200_000) * 1.0, np.random.default_rng(5))[:, 0]
    assert y.var() == pytest.approx(2.0 * math.tanh(0.5), rel=0.02)


def test_stationary_from_the_first_sample():
    """The filters start from their stationary state: the ensemble sigma at t[0] is sigma."""
    turb = DrydenTurbulence(SIGMA, SCALE, V)
    t = np.arange(3) * 0.01
    first = np.array([turb.sample(t, np.random.default_rng(s))[0] for s in range(1000)])
    np.testing.assert_allclose(first.std(axis=0) / np.array(SIGMA), 1.0, atol=0.1)


def test_same_seed_identical_other_seed_different(dryden):
    t = grid(30.0, 100.0)
    a = dryden.sample(t, np.random.default_rng(7))
    b = dryden.sample(t, np.random.default_rng(7))
    c = dryden.sample(t, np.random.default_rng(8))
    assert np.array_equal(a, b)
    assert not np.any(np.all(a == c, axis=0))


def test_longer_record_extends_shorter(dryden):
    t = grid(10.0, 100.0)
    short = dryden.sample(t[:300], np.random.default_rng(11))
    full = dryden.sample(t, np.random.default_rng(11))
    np.testing.assert_allclose(full[:300], short, rtol=0, atol=1e-15)


def test_zero_sigma_axis_is_exactly_zero():
    turb = DrydenTurbulence((0.0, 0.0, 0.2), (100.0, 100.0, 100.0), V)
    out = turb.sample(grid(20.0, 50.0), np.random.default_rng(1))
    assert np.all(out[:, :2] == 0.0)
    assert np.all(out[:, 2] != 0.0)
    # the other axes' draws do not depend on sigma
    other = DrydenTurbulence((0.3, 0.1, 0.2), (100.0, 100.0, 100.0), V)
    np.testing.assert_array_equal(
        other.sample(grid(20.0, 50.0), np.random.default_rng(1))[:, 2], out[:, 2]
    )


def test_uneven_or_short_time_grid_rejected(dryden):
    t = grid(1.0, 100.0)
    t[50] += 1e-3
    with pytest.raises(ValueError, match="uniformly spaced"):
        dryden.sample(t, np.random.default_rng(0))
    with pytest.raises(ValueError, match="at least 2"):
        dryden.sample(np.array([0.0]), np.random.default_rng(0))
    assert dryden.sample(np.array([]), np.random.default_rng(0)).shape == (0, 3)


def test_airspeed_floored_near_hover():
    hover = DrydenTurbulence(SIGMA, SCALE, 0.0)
    assert hover.speed_mps == FROZEN_TURBULENCE_MIN_AIRSPEED_MPS
    floor = DrydenTurbulence(SIGMA, SCALE, FROZEN_TURBULENCE_MIN_AIRSPEED_MPS)
    w = np.logspace(-3, 1, 9)
    np.testing.assert_array_equal(hover.psd(w), floor.psd(w))
    # fine steps at hover stay well conditioned (tau = 30 s, dt = 1 ms)
    y = hover.sample(grid(5.0, 1000.0), np.random.default_rng(2))
    assert np.all(np.isfinite(y))


def test_mil_low_altitude_at_100_m():
    sigma, scale = mil_low_altitude(0.2, 100.0)
    h_ft = 100.0 / FT
    k = 0.177 + 0.000823 * h_ft
    assert scale[2] == pytest.approx(100.0)  # L_w = h
    np.testing.assert_allclose(scale[:2], h_ft / k**1.2 * FT)
    assert scale[0] == pytest.approx(262.79, abs=0.01)
    np.testing.assert_allclose(sigma, [0.2 / k**0.4, 0.2 / k**0.4, 0.2])
    assert sigma[0] / sigma[2] == pytest.approx(1.3800, abs=1e-4)


# --------------------------------------------------------------------------- composite


def test_composite_is_sum_of_parts():
    parts = (
        SteadyWind((1.0, 1.0, -1.0)),
        StepWind(5.0, (0.0, 0.0, -1.0)),
        SinusoidWind.paper_case4(),
        DrydenTurbulence((0.2, 0.05, 0.1), (100.0, 100.0, 100.0), V),
        DrydenTurbulence((0.1, 0.1, 0.1), (50.0, 50.0, 50.0), V),
    )
    t = grid(50.0, 100.0)
    total = CompositeWind(parts).sample(t, np.random.default_rng(4))
    rng = np.random.default_rng(4)
    expected = np.zeros((t.size, 3))
    for part in parts:
        expected = expected + part.sample(t, rng)
    np.testing.assert_array_equal(total, expected)
    w = np.logspace(-2, 1, 7)
    np.testing.assert_allclose(CompositeWind(parts).psd(w), parts[3].psd(w) + parts[4].psd(w))
    assert np.all(CompositeWind(()).sample(t, rng) == 0.0)


# --------------------------------------------------------------------------- config


def test_build_paper_case5():
    cfg = {
        "sinusoid": {"period_s": 50.0, "amplitude_mps": [2.0, 0.5, -1.0]},
        "turbulence": {"sigma_mps": [0.2, 0.05, 0.1], "scale_m": [100.0, 100.0, 100.0]},
    }
    wind = build_wind(OmegaConf.create(cfg), V, H)
    assert wind.parts == (
        SinusoidWind(50.0, (2.0, 0.5, -1.0)),
        DrydenTurbulence((0.2, 0.05, 0.1), (100.0, 100.0, 100.0), V),
    )


def test_build_all_blocks_in_order():
    cfg = {
        "turbulence": {"intensity_mps": 0.2},
        "step": {"t0_s": 5.0, "delta_mps": [0, 0, -1]},
        "mean_mps": [1, 1, -1],
    }
    kinds = [type(p) for p in build_wind(cfg, V, H).parts]
    assert kinds == [SteadyWind, StepWind, DrydenTurbulence]
    turb = build_wind(cfg, V, H).parts[2]
    sigma, scale = mil_low_altitude(0.2, H)
    np.testing.assert_allclose(turb.sigma, sigma)
    np.testing.assert_allclose(turb.scale_m, scale)


@pytest.mark.parametrize("cfg", [None, {}])
def test_build_empty_is_calm(cfg):
    wind = build_wind(cfg, V, H)
    assert wind.parts == ()


TURB = {"sigma_mps": [0.2, 0.2, 0.2], "scale_m": [100.0, 100.0, 100.0]}
GUST = {"t0_s": 2.0, "length_m": 60.0, "amplitude_mps": [0.0, 0.0, -2.0]}
SHEAR_POWER = {"ref_altitude_m": 100.0, "ref_mps": [-3.0, 1.0, 0.0], "exponent": 0.143}


@pytest.mark.parametrize(
    ("cfg", "key"),
    [
        (
            {"turbulence": {**TURB, "sigma_mps": [0.2, 0.2, -0.1]}},
            "case.wind.turbulence.sigma_mps[2]",
        ),
        (
            {"turbulence": {**TURB, "scale_m": [0.0, 100.0, 100.0]}},
            "case.wind.turbulence.scale_m[0]",
        ),
        (
            {"turbulence": {**TURB, "scale_m": [100.0, -5.0, 100.0]}},
            "case.wind.turbulence.scale_m[1]",
        ),
        ({"turbulence": {**TURB, "sigma_mps": [0.2, 0.2]}}, "case.wind.turbulence.sigma_mps"),
        ({"turbulence": {"sigma_mps": [0.2, 0.2, 0.2]}}, "case.wind.turbulence.scale_m"),
        ({"turbulence": {**TURB, "intensity_mps": 0.2}}, "case.wind.turbulence.sigma_mps"),
        ({"turbulence": {"intensity_mps": -0.2}}, "case.wind.turbulence.intensity_mps"),
        ({"turbulence": {**TURB, "seed": 3}}, "case.wind.turbulence.seed"),
        ({"turbulence": [0.2, 0.2, 0.2]}, "case.wind.turbulence"),
        (
            {"sinusoid": {"period_s": 0.0, "amplitude_mps": [2, 0.5, -1]}},
            "case.wind.sinusoid.period_s",
        ),
        (
            {"sinusoid": {"period_s": 50.0, "amplitude_mps": [2, 0.5]}},
            "case.wind.sinusoid.amplitude_mps",
        ),
        (
            {"sinusoid": {"period_s": float("nan"), "amplitude_mps": [2, 0.5, -1]}},
            "case.wind.sinusoid.period_s",
        ),
        ({"mean_mps": [0.0, float("nan"), -1.0]}, "case.wind.mean_mps[1]"),
        ({"mean_mps": [0.0, "one", -1.0]}, "case.wind.mean_mps[1]"),
        ({"mean_mps": [0.0, -1.0]}, "case.wind.mean_mps"),
        ({"step": {"t0_s": float("inf"), "delta_mps": [0, 0, -1]}}, "case.wind.step.t0_s"),
        ({"step": {"t0_s": 5.0, "delta_mps": [0, 0, -1, 0]}}, "case.wind.step.delta_mps"),
        ({"step": {"delta_mps": [0, 0, -1]}}, "case.wind.step.t0_s"),
        ({"gusts": {"t0_s": 5.0}}, "case.wind.gusts"),
        (
            {"one_minus_cosine": {"t0_s": 1.0, "length_m": 0.0, "amplitude_mps": [0, 0, 1]}},
            "case.wind.one_minus_cosine.length_m",
        ),
        (
            {"one_minus_cosine": [GUST, {**GUST, "amplitude": [0, 0, 1]}]},
            "case.wind.one_minus_cosine[1].amplitude",
        ),
        ({"one_minus_cosine": []}, "case.wind.one_minus_cosine"),
        ({"ramp": {"t0_s": 5.0, "t1_s": 5.0, "delta_mps": [1, 0, 0]}}, "case.wind.ramp.t1_s"),
        ({"ramp": {"t0_s": 5.0, "t1_s": 6.0}}, "case.wind.ramp.delta_mps"),
        (
            {"shear": {"ref_altitude_m": 100.0, "ref_mps": [3, 0, 0]}},
            "case.wind.shear.exponent",
        ),
        (
            {"shear": {**SHEAR_POWER, "gradient_per_s": [0.1, 0, 0]}},
            "case.wind.shear.exponent",
        ),
        ({"shear": {**SHEAR_POWER, "ref_altitude_m": 0.0}}, "case.wind.shear.ref_altitude_m"),
        ({"shear": {**SHEAR_POWER, "exponent": 2.0}}, "case.wind.shear.exponent"),
    ],
)
def test_bad_config_names_key(cfg, key):
    with pytest.raises(ConfigError, match=re.escape(f"'{key}'")):
        build_wind(cfg, V, H)


def test_unknown_key_lists_valid_keys():
    with pytest.raises(ConfigError, match="mean_mps, step, sinusoid, turbulence, one_minus_cosine"):
        build_wind({"steady": [0, 0, 0]}, V, H)


def test_non_mapping_config_rejected():
    with pytest.raises(ConfigError, match=re.escape("'vehicle.gust'")):
        build_wind([1, 2, 3], V, H, prefix="vehicle.gust.")


# --------------------------------------------------------------------------- gust, ramp, shear


def test_one_minus_cosine_is_the_closed_form_over_its_length():
    """60 m at 30 m/s: T = 2 s; w = A/2 (1 - cos(2 pi (t - t0)/T)) on [t0, t0 + T], else 0."""
    t = np.linspace(0.0, 6.0, 601)
    w = build_wind({"one_minus_cosine": GUST}, V, H).sample(t, None)
    T = 60.0 / V
    phase = (t - 2.0) / T
    expect = np.where((phase >= 0) & (phase <= 1), -1.0 * (1 - np.cos(2 * np.pi * phase)), 0.0)
    assert np.max(np.abs(w[:, 2] - expect)) < 1e-15
    assert np.all(w[:, :2] == 0.0)
    assert w[np.argmin(np.abs(t - (2.0 + T / 2))), 2] == pytest.approx(-2.0, abs=1e-12)  # peak
    # MIL-F-8785C rising half: (1 - cos(pi x / d_m)) / 2 with d_m = length / 2, x = V (t - t0)
    rise = (t >= 2.0) & (t <= 2.0 + T / 2)
    x = V * (t[rise] - 2.0)
    assert np.allclose(w[rise, 2], -2.0 * 0.5 * (1 - np.cos(np.pi * x / 30.0)), atol=1e-14)


def test_gust_duration_follows_the_speed_at_its_onset():
    gust = build_wind({"one_minus_cosine": GUST}, V, H, speed_at=lambda t: 15.0 + t).parts[0]
    assert gust.speed_mps == 17.0 and gust.duration_s == pytest.approx(60.0 / 17.0)


def test_a_list_of_gusts_is_their_sum():
    second = {"t0_s": 3.0, "length_m": 30.0, "amplitude_mps": [1.0, 0.5, 0.0]}
    t = np.linspace(0.0, 6.0, 301)
    both = build_wind({"one_minus_cosine": [GUST, second]}, V, H).sample(t, None)
    a = OneMinusCosineGust(2.0, 60.0, (0.0, 0.0, -2.0), V).sample(t)
    b = OneMinusCosineGust(3.0, 30.0, (1.0, 0.5, 0.0), V).sample(t)
    assert np.array_equal(both, a + b)


def test_ramp_is_linear_between_its_times():
    t = np.array([0.0, 5.0, 7.5, 10.0, 15.0, 20.0])
    w = RampWind(5.0, 15.0, (2.0, 0.0, -1.0)).sample(t)
    assert np.allclose(w[:, 0], [0.0, 0.0, 0.5, 1.0, 2.0, 2.0], atol=1e-15)
    assert np.allclose(w[:, 2], [0.0, 0.0, -0.25, -0.5, -1.0, -1.0], atol=1e-15)
    built = build_wind({"ramp": {"t0_s": 5.0, "t1_s": 15.0, "delta_mps": [2.0, 0.0, -1.0]}}, V, H)
    assert np.array_equal(built.sample(t, None), w)


def test_power_law_shear():
    """w(h) = ref (h / h_ref)^alpha, 0 at and below the ground."""
    shear = build_wind({"shear": SHEAR_POWER}, V, H).shear
    for h in (0.0, 10.0, 100.0, 166.0):
        f = (h / 100.0) ** 0.143
        assert shear.at_altitude(h) == pytest.approx((-3.0 * f, 1.0 * f, 0.0), abs=1e-15)
    assert shear.at_altitude(-5.0) == (0.0, 0.0, 0.0)


def test_linear_shear_and_shear_is_not_in_the_time_samples():
    cfg = {"ref_altitude_m": 100.0, "ref_mps": [1.0, 0.0, 0.0], "gradient_per_s": [0.02, 0, 0.01]}
    wind = build_wind({"shear": cfg, "mean_mps": [0.5, 0.0, 0.0]}, V, H)
    assert wind.shear == ShearWind(100.0, (1.0, 0.0, 0.0), gradient=(0.02, 0.0, 0.01))
    assert wind.shear.at_altitude(150.0) == pytest.approx((2.0, 0.0, 0.5), abs=1e-15)
    assert np.array_equal(wind.sample(np.zeros(2), None), [[0.5, 0, 0], [0.5, 0, 0]])


# --------------------------------------------------------------------------- along a plan's path


def _turb_wind():
    return CompositeWind((SteadyWind((1.0, 1.0, -1.0)), DrydenTurbulence(SIGMA, SCALE, V)))


def test_along_a_straight_path_north_is_the_plain_record():
    """Constant speed V0 and heading north: tau = t, the record of `sample` (same draws)."""
    t = grid(20.0, 100.0)
    plain = _turb_wind().sample(t, np.random.default_rng(5))
    along = _turb_wind().sample_along(t, np.random.default_rng(5), V * t, np.zeros(t.size))
    assert np.max(np.abs(along - plain)) < 1e-12  # measured ~1e-16 (tau round-off)


def test_along_a_path_turns_with_the_heading_and_slows_with_the_speed():
    """Heading east: north = -lateral, east = longitudinal. Half the speed: the record at t/2."""
    t = grid(20.0, 100.0)
    turb = DrydenTurbulence(SIGMA, SCALE, V)
    rec = turb.sample(grid(40.0, 100.0), np.random.default_rng(5))
    east = CompositeWind((turb,)).sample_along(
        t, np.random.default_rng(5), V * t, np.full(t.size, np.pi / 2)
    )
    n = t.size
    assert np.max(np.abs(east - np.stack([-rec[:n, 1], rec[:n, 0], rec[:n, 2]], 1))) < 1e-12
    slow = CompositeWind((turb,)).sample_along(
        t, np.random.default_rng(5), 0.5 * V * t, np.zeros(n)
    )
    assert np.max(np.abs(slow[::2] - rec[: (n + 1) // 2])) < 1e-12
    assert np.max(np.abs(slow[1::2] - 0.5 * (rec[: n // 2] + rec[1 : n // 2 + 1]))) < 1e-12
