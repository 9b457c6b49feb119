"""Wind fields: the paper's steady, step, Eq. (36) sinusoid and Dryden turbulence, plus discrete
1-cosine gusts, linear ramps and an altitude shear profile.

Every component is a small frozen dataclass with

    sample(t, rng) -> ndarray (len(t), 3)   wind [m/s] in NED inertial axes: (ug north, vg east,
                                           wg down); an updraft is wg < 0.

`t` is a 1-D array of times [s]; `rng` is a `numpy.random.Generator` (the module never touches
the global numpy random state). Deterministic components ignore `rng` and draw nothing from it.
`DrydenTurbulence` and `CompositeWind` also offer `psd(omega)`, the analytic one-sided power
spectral density [m^2/s^2 per rad/s], shape (len(omega), 3), normalised so that its integral over
omega in (0, inf) is sigma^2 per axis.

YAML schema of a case's `wind` block (`build_wind`; all keys optional, a missing block means the
component is absent, an empty or null block means no wind at all):

    mean_mps: [0.0, 0.0, -1.0]                   # steady part (ug, vg, wg) [m/s]
    step:                                        # 0 before t0_s, delta_mps from t0_s on
      t0_s: 5.0                                  # [s], any finite time
      delta_mps: [0.0, 0.0, -1.0]                # [m/s]
    sinusoid:                                    # Eq. (36), see SinusoidWind
      period_s: 50.0                             # T_m [s], > 0
      amplitude_mps: [2.0, 0.5, -1.0]            # (A_u, A_v, A_w) [m/s]
    turbulence:                                  # Dryden, MIL-F-8785C; either
      sigma_mps: [0.2, 0.2, 0.2]                 #   intensities per axis [m/s], >= 0 (0: axis off)
      scale_m: [100.0, 100.0, 100.0]             #   scale lengths L per axis [m], > 0
    # turbulence: {intensity_mps: 0.2}           # or sigma_w only: sigma and L from the MIL
                                                 # low-altitude rules at the case altitude
    one_minus_cosine:                            # discrete gust (a mapping or a list of them)
      t0_s: 5.0                                  # [s] gust onset
      length_m: 60.0                             # [m] flown distance the gust spans, > 0
      amplitude_mps: [0.0, 0.0, -2.0]            # peak (u, v, w) [m/s]
    ramp:                                        # linear ramp (a mapping or a list of them)
      t0_s: 5.0                                  # [s] start: 0 before
      t1_s: 15.0                                 # [s] end, > t0_s: delta_mps after
      delta_mps: [2.0, 0.0, 0.0]                 # [m/s]
    shear:                                       # wind varying with altitude h (not time)
      ref_altitude_m: 100.0                      # h_ref [m], > 0
      ref_mps: [3.0, 0.0, 0.0]                   # wind at h_ref [m/s]
      exponent: 0.143                            # power law: ref (h / h_ref)^exponent, h >= 0; or
    # gradient_per_s: [0.05, 0.0, 0.0]           # linear: ref + gradient (h - h_ref) [1/s]

Every bad value (wrong type, NaN/inf, wrong list length, out of range, unknown key, both
turbulence forms at once) raises `ConfigError` naming the full dotted key, e.g.
"case.wind.turbulence.sigma_mps[2]".

Dryden turbulence is modelled as frozen turbulence convected past the vehicle at its airspeed V,
with the longitudinal form on the north axis and the lateral/vertical form on east and down: this
is exact for flight along north (the paper's cases fly level, and set sigma per inertial axis).
With a flight plan the turbulence follows the plan's path instead (`CompositeWind.sample_along`):
the record is generated in path axes (longitudinal along the track, lateral to its right,
vertical) on a grid of convected time tau = s / V0 (s: flown distance along the plan's reference
speed, V0: the filters' speed) and read at tau(t), then rotated from the track heading psi(t)
into NED. A deceleration therefore slows the record down and a turn turns the longitudinal form
with the track. What stays approximate: distance is the reference ground distance (not the air
distance: off by the mean wind, 1 m/s in 15-40 m/s), the path's curvature is ignored (a 90 deg turn
at 25 m/s has a radius of 240 m against L = 100 m), and per-axis sigma and L are read as
(longitudinal, lateral, vertical), which for flight north is the inertial reading above.

The 1-cosine gust spans `length_m` of flown distance; its duration is length_m / V with V the
reference ground speed at t0_s (`speed_at(t0_s)` of `build_wind`: the case speed, or the plan's
speed at t0_s), held constant across the gust:
    w(t) = A/2 (1 - cos(2 pi (t - t0) / T)),  t0 <= t <= t0 + T,  T = length_m / V; 0 elsewhere.
It is MIL-F-8785C's discrete gust (1 - cos(pi x / d_m)) / 2 rising over d_m = length_m / 2, with
its mirror image falling back to zero over the second half.

The shear is a function of altitude, not time: `CompositeWind.sample` leaves it out and the
simulator adds `CompositeWind.shear.at_altitude(h)` at each RK4 stage's altitude.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import linalg, signal

from .. import config
from ..errors import ConfigError

Vec3 = tuple[float, float, float]

# Frozen turbulence (Taylor's hypothesis) maps the spatial Dryden spectrum to time with t = x / V;
# it only holds when V is well above the turbulence sigma. Near hover V -> 0 would give infinitely
# slow, infinitely strong low-frequency content, so the convection speed is floored here.
FROZEN_TURBULENCE_MIN_AIRSPEED_MPS = 5.0

FT = 0.3048  # m per international foot (the MIL rules are written in feet)

# MIL-F-8785C low-altitude model validity: 10 ft < h < 1000 ft; h is clipped into it.
_MIL_H_MIN_FT = 10.0
_MIL_H_MAX_FT = 1000.0

# Uniform-sampling check of sample(): relative tolerance on each time step (float round-off of
# np.arange/linspace grids is ~1e-12 relative; a truly uneven grid is off by far more).
_DT_RTOL = 1e-6

# Paper, Eq. (36), case 4: ug = 2 sin^2(2 pi t/Tm), vg = 0.5, wg = -sin(2 pi t/Tm), Tm = 50 s.
PAPER_CASE4_PERIOD_S = 50.0
PAPER_CASE4_AMPLITUDE_MPS: Vec3 = (2.0, 0.5, -1.0)


def _vec3(name: str, value: Any, lo: float | None = None) -> Vec3:
    """A finite 3-vector as a tuple of floats (ValueError otherwise): constructor validation."""
    arr = np.asarray(value, dtype=float)
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    if lo is not None and np.any(arr < lo):
        raise ValueError(f"{name} must be >= {lo} on every axis, got {value!r}")
    return tuple(float(x) for x in arr)


def _times(t: Any) -> np.ndarray:
    """Times as a 1-D float array [s]."""
    t = np.asarray(t, dtype=float)
    if t.ndim != 1:
        raise ValueError(f"t must be a 1-D array of times, got shape {t.shape}")
    return t


# --------------------------------------------------------------------------- deterministic parts


@dataclass(frozen=True)
class SteadyWind:
    """Constant wind `mean` (ug, vg, wg) [m/s]."""

    mean: Vec3

    def __post_init__(self):
        object.__setattr__(self, "mean", _vec3("SteadyWind.mean", self.mean))

    def sample(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(len(t), 3) [m/s]; draws nothing from `rng`."""
        t = _times(t)
        return np.broadcast_to(np.asarray(self.mean), (t.size, 3)).copy()


@dataclass(frozen=True)
class StepWind:
    """Step gust: 0 for t < t0_s, `delta` [m/s] for t >= t0_s (case 1: wg = -1 after 5 s)."""

    t0_s: float
    delta: Vec3

    def __post_init__(self):
        if not math.isfinite(self.t0_s):
            raise ValueError(f"StepWind.t0_s must be finite, got {self.t0_s!r}")
        object.__setattr__(self, "t0_s", float(self.t0_s))
        object.__setattr__(self, "delta", _vec3("StepWind.delta", self.delta))

    def sample(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(len(t), 3) [m/s]; draws nothing from `rng`."""
        t = _times(t)
        on = (t >= self.t0_s).astype(float)
        return on[:, None] * np.asarray(self.delta)[None, :]


@dataclass(frozen=True)
class SinusoidWind:
    """The paper's Eq. (36) three-dimensional gust, with T = period_s and (Au, Av, Aw) = amplitude:

        ug = Au sin^2(2 pi t / T)
        vg = Av            for t > 0 (0 for t <= 0: the gust starts with the run)
        wg = Aw sin(2 pi t / T)

    Case 4 uses Au = 2, Av = 0.5, Aw = -1 m/s, T = 50 s (`SinusoidWind.paper_case4()`); wg < 0 is
    an updraft during the first half period.
    """

    period_s: float
    amplitude: Vec3

    def __post_init__(self):
        if not (math.isfinite(self.period_s) and self.period_s > 0.0):
            raise ValueError(f"SinusoidWind.period_s must be finite and > 0, got {self.period_s!r}")
        object.__setattr__(self, "period_s", float(self.period_s))
        object.__setattr__(self, "amplitude", _vec3("SinusoidWind.amplitude", self.amplitude))

    @classmethod
    def paper_case4(cls) -> SinusoidWind:
        return cls(PAPER_CASE4_PERIOD_S, PAPER_CASE4_AMPLITUDE_MPS)

    def sample(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(len(t), 3) [m/s]; draws nothing from `rng`."""
        t = _times(t)
        au, av, aw = self.amplitude
        s = np.sin(2.0 * math.pi * t / self.period_s)
        out = np.empty((t.size, 3))
        out[:, 0] = au * s**2
        out[:, 1] = np.where(t > 0.0, av, 0.0)
        out[:, 2] = aw * s
        return out


@dataclass(frozen=True)
class OneMinusCosineGust:
    """Discrete gust A/2 (1 - cos(2 pi (t - t0)/T)) on [t0, t0 + T], T = length_m / speed_mps."""

    t0_s: float
    length_m: float
    amplitude: Vec3
    speed_mps: float  # reference ground speed that maps the gust's length to its duration

    def __post_init__(self):
        for name in ("t0_s", "length_m", "speed_mps"):
            value = getattr(self, name)
            if not math.isfinite(value) or (name != "t0_s" and value <= 0.0):
                raise ValueError(f"OneMinusCosineGust.{name} must be finite (> 0), got {value!r}")
        object.__setattr__(self, "amplitude", _vec3("OneMinusCosineGust.amplitude", self.amplitude))

    @property
    def duration_s(self) -> float:
        """T = length / V [s]."""
        return self.length_m / self.speed_mps

    def sample(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(len(t), 3) [m/s]; draws nothing from `rng`."""
        t = _times(t)
        phase = (t - self.t0_s) / self.duration_s
        on = (phase >= 0.0) & (phase <= 1.0)
        shape = np.where(on, 0.5 * (1.0 - np.cos(2.0 * math.pi * phase)), 0.0)
        return shape[:, None] * np.asarray(self.amplitude)[None, :]


@dataclass(frozen=True)
class RampWind:
    """Linear ramp: 0 before t0_s, delta (t - t0)/(t1 - t0) between, delta after t1_s [m/s]."""

    t0_s: float
    t1_s: float
    delta: Vec3

    def __post_init__(self):
        if not (math.isfinite(self.t0_s) and math.isfinite(self.t1_s) and self.t1_s > self.t0_s):
            raise ValueError(f"RampWind needs finite t0 < t1, got {self.t0_s!r}, {self.t1_s!r}")
        object.__setattr__(self, "delta", _vec3("RampWind.delta", self.delta))

    def sample(self, t: np.ndarray, rng: np.random.Generator | None = None) -> np.ndarray:
        """(len(t), 3) [m/s]; draws nothing from `rng`."""
        t = _times(t)
        f = np.clip((t - self.t0_s) / (self.t1_s - self.t0_s), 0.0, 1.0)
        return f[:, None] * np.asarray(self.delta)[None, :]


@dataclass(frozen=True)
class ShearWind:
    """Wind against altitude h [m]: power law ref (max(h, 0)/h_ref)^exponent, or linear
    ref + gradient (h - h_ref) when `gradient` is given (exponent then None)."""

    ref_altitude_m: float
    ref: Vec3
    exponent: float | None = None
    gradient: Vec3 | None = None

    def __post_init__(self):
        if not (math.isfinite(self.ref_altitude_m) and self.ref_altitude_m > 0.0):
            raise ValueError(f"ShearWind.ref_altitude_m must be > 0, got {self.ref_altitude_m!r}")
        object.__setattr__(self, "ref", _vec3("ShearWind.ref", self.ref))
        if (self.exponent is None) == (self.gradient is None):
            raise ValueError("ShearWind needs exactly one of exponent, gradient")
        if self.gradient is not None:
            object.__setattr__(self, "gradient", _vec3("ShearWind.gradient", self.gradient))
        elif not math.isfinite(self.exponent):
            raise ValueError(f"ShearWind.exponent must be finite, got {self.exponent!r}")

    def at_altitude(self, h: float) -> Vec3:
        """NED wind [m/s] at altitude h [m] (a float: called at every RK4 stage)."""
        if self.gradient is not None:
            dh = h - self.ref_altitude_m
            return tuple(r + g * dh for r, g in zip(self.ref, self.gradient, strict=True))
        f = (max(h, 0.0) / self.ref_altitude_m) ** self.exponent
        return (self.ref[0] * f, self.ref[1] * f, self.ref[2] * f)


# --------------------------------------------------------------------------- Dryden turbulence


def mil_low_altitude(sigma_w: float, altitude_m: float) -> tuple[np.ndarray, np.ndarray]:
    """MIL-F-8785C low-altitude Dryden intensities and scales from sigma_w [m/s] and h [m].

    With h in feet (clipped to the model's validity range 10..1000 ft):
        L_w = h,  L_u = L_v = h / (0.177 + 0.000823 h)^1.2,
        sigma_u = sigma_v = sigma_w / (0.177 + 0.000823 h)^0.4.
    Returns (sigma (3,) [m/s], L (3,) [m]) in (u, v, w) order. At 100 m: L_w = 100 m,
    L_u = L_v = 262.8 m, sigma_u = sigma_v = 1.380 sigma_w.
    """
    if not (math.isfinite(sigma_w) and sigma_w >= 0.0):
        raise ValueError(f"sigma_w must be finite and >= 0, got {sigma_w!r}")
    if not (math.isfinite(altitude_m) and altitude_m > 0.0):
        raise ValueError(f"altitude_m must be finite and > 0, got {altitude_m!r}")
    h_ft = min(max(altitude_m / FT, _MIL_H_MIN_FT), _MIL_H_MAX_FT)
    k = 0.177 + 0.000823 * h_ft
    l_uv = h_ft / k**1.2 * FT
    s_uv = sigma_w / k**0.4
    sigma = np.array([s_uv, s_uv, sigma_w])
    scale = np.array([l_uv, l_uv, h_ft * FT])
    return sigma, scale


def _unit_dryden_ss(axis: int, scale_m: float, speed: float) -> tuple[np.ndarray, ...]:
    """Continuous Dryden filter for sigma = 1 as a cascade state-space realisation (A, B, C, D).

    axis 0 (longitudinal): H_u = sqrt(2L/(pi V)) / (1 + tau s), tau = L / V, one lag state.
    axes 1, 2 (lateral, vertical): H = sqrt(L/(pi V)) (1 + sqrt(3) tau s) / (1 + tau s)^2, written
    as two lags in series, x1 = u/(1 + tau s), x2 = x1/(1 + tau s), y = K (sqrt(3) x1 +
    (1 - sqrt(3)) x2). The cascade keeps A (and so the ZOH matrix exp(A dt)) lower triangular:
    each state is then a first-order recursion, well conditioned even for dt << tau, where the
    transfer-function (polynomial) form of the double pole near z = 1 loses all its digits.
    """
    tau = scale_m / speed
    if axis == 0:
        a = np.array([[-1.0 / tau]])
        b = np.array([[1.0 / tau]])
        c = np.array([[math.sqrt(2.0 * tau / math.pi)]])
    else:
        a = np.array([[-1.0 / tau, 0.0], [1.0 / tau, -1.0 / tau]])
        b = np.array([[1.0 / tau], [0.0]])
        c = math.sqrt(tau / math.pi) * np.array([[math.sqrt(3.0), 1.0 - math.sqrt(3.0)]])
    return a, b, c, np.zeros((1, 1))


def _zoh(ss: tuple[np.ndarray, ...], dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretisation (Ad (n,n), Bd (n,), Cd (n,)) of a cascade."""
    ad, bd, cd, _, _ = signal.cont2discrete(ss, dt, method="zoh")
    upper = np.triu(ad, 1)
    # exp of a lower-triangular A is lower triangular; expm's pivoted solves may leave round-off.
    if np.any(np.abs(upper) > 1e-12 * np.abs(ad).max()):
        raise RuntimeError(f"ZOH matrix of a cascade realisation is not lower triangular: {ad}")
    return ad - upper, bd[:, 0], cd[0]


def _stationary_root(ad: np.ndarray, bd: np.ndarray, q: float) -> np.ndarray:
    """S (n,n) with S S^T = stationary covariance of x[k+1] = Ad x[k] + Bd w[k], var(w) = q.

    Starting the filter from a state drawn with this covariance makes the record stationary from
    its first sample (no start-up transient with too little variance over the first few L/V).
    """
    p = linalg.solve_discrete_lyapunov(ad, q * np.outer(bd, bd))
    w, v = np.linalg.eigh(0.5 * (p + p.T))
    # eigh, not cholesky: robust if round-off leaves P (nearly singular for dt << tau) indefinite.
    return v * np.sqrt(np.clip(w, 0.0, None))[None, :]


@functools.lru_cache(maxsize=64)
def _discrete_filter(axis: int, scale_m: float, speed: float, dt: float) -> tuple[np.ndarray, ...]:
    """(Ad, Bd, Cd, S) of one unit-sigma axis at step dt, read-only.

    Cached because Monte Carlo runs rediscretise the same filters for every seed, and expm is
    the cost of a short record.
    """
    ad, bd, cd = _zoh(_unit_dryden_ss(axis, scale_m, speed), dt)
    root = _stationary_root(ad, bd, math.pi / dt)
    for arr in (ad, bd, cd, root):
        arr.setflags(write=False)
    return ad, bd, cd, root


def _simulate(ad: np.ndarray, bd: np.ndarray, x0: np.ndarray, w: np.ndarray) -> np.ndarray:
    """States (N, n) of x[k+1] = Ad x[k] + Bd w[k], x[0] = x0, Ad lower triangular.

    State i obeys x_i[k+1] = Ad_ii x_i[k] + e_i[k], e_i = sum_{j<i} Ad_ij x_j + Bd_i w, a
    first-order recursion run by lfilter (b = [0, 1], a = [1, -Ad_ii], zi = x0_i gives
    y[0] = x0_i, y[k] = Ad_ii y[k-1] + e[k-1]) instead of a Python loop over N.
    """
    x = np.empty((w.size, ad.shape[0]))
    for i in range(ad.shape[0]):
        e = bd[i] * w + x[:, :i] @ ad[i, :i]
        x[:, i] = signal.lfilter([0.0, 1.0], [1.0, -ad[i, i]], e, zi=[x0[i]])[0]
    return x


def _uniform_step(t: np.ndarray) -> float:
    """The constant time step of t [s]; ValueError if t is not uniformly spaced and increasing."""
    if t.size < 2:
        raise ValueError("Dryden turbulence needs at least 2 uniformly spaced times to set dt")
    steps = np.diff(t)
    dt = float((t[-1] - t[0]) / (t.size - 1))
    if not (dt > 0.0 and np.all(np.abs(steps - dt) <= _DT_RTOL * dt)):
        raise ValueError(
            "Dryden turbulence needs uniformly spaced, increasing times: steps range "
            f"{steps.min():.6g}..{steps.max():.6g} s (relative tolerance {_DT_RTOL:g})"
        )
    return dt


@dataclass(frozen=True)
class DrydenTurbulence:
    """Zero-mean Dryden turbulence (MIL-F-8785C), sigma (3,) [m/s], scale_m = L (3,) [m].

    Each axis is white noise through its Dryden filter (see `_unit_dryden_ss`), discretised
    exactly with a zero-order hold at the sample step dt. The input noise has variance pi/dt: a
    held sample of continuous white noise with one-sided PSD 1 over omega in (0, inf) (two-sided
    intensity pi), which is the normalisation in which |H(j omega)|^2 integrates to sigma^2. The
    filter starts from its stationary state, so the record is stationary from t[0]. The held
    input makes the realised variance smaller by O((dt V / L)^2) (u axis: (2 tau/dt)
    tanh(dt/(2 tau)), tau = L/V), i.e. negligible for dt << L/V.

    airspeed_mps is the convection speed of the frozen turbulence; it is floored at
    FROZEN_TURBULENCE_MIN_AIRSPEED_MPS (see `speed_mps`). An axis with sigma = 0 is exactly 0.
    """

    sigma: Vec3
    scale_m: Vec3
    airspeed_mps: float

    def __post_init__(self):
        object.__setattr__(self, "sigma", _vec3("DrydenTurbulence.sigma", self.sigma, lo=0.0))
        scale = _vec3("DrydenTurbulence.scale_m", self.scale_m)
        if min(scale) <= 0.0:
            raise ValueError(f"DrydenTurbulence.scale_m must be > 0 on every axis, got {scale}")
        object.__setattr__(self, "scale_m", scale)
        if not (math.isfinite(self.airspeed_mps) and self.airspeed_mps >= 0.0):
            raise ValueError(f"airspeed_mps must be finite and >= 0, got {self.airspeed_mps!r}")
        object.__setattr__(self, "airspeed_mps", float(self.airspeed_mps))

    @property
    def speed_mps(self) -> float:
        """Convection speed V used by the filters [m/s]: the airspeed, floored for near-hover."""
        return max(self.airspeed_mps, FROZEN_TURBULENCE_MIN_AIRSPEED_MPS)

    def psd(self, omega: np.ndarray) -> np.ndarray:
        """Analytic one-sided PSD per axis at omega [rad/s] -> (len(omega), 3) [m^2/s^2 / (rad/s)].

        Phi_u = sigma^2 (2L/(pi V)) / (1 + (L w/V)^2),
        Phi_v,w = sigma^2 (L/(pi V)) (1 + 3 (L w/V)^2) / (1 + (L w/V)^2)^2;
        each integrates to sigma^2 over omega in (0, inf).
        """
        omega = np.asarray(omega, dtype=float)
        speed = self.speed_mps
        out = np.empty((omega.size, 3))
        for axis, (sig, scale) in enumerate(zip(self.sigma, self.scale_m, strict=True)):
            x2 = (scale * omega.ravel() / speed) ** 2
            if axis == 0:
                shape = 2.0 * scale / (math.pi * speed) / (1.0 + x2)
            else:
                shape = scale / (math.pi * speed) * (1.0 + 3.0 * x2) / (1.0 + x2) ** 2
            out[:, axis] = sig * sig * shape
        return out

    def sample(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(len(t), 3) [m/s] on a uniform grid t (ValueError otherwise).

        Draws, in this order, 3 x 2 standard normals for the initial filter states, then
        (len(t), 3) standard normals, row-major, for the inputs: a longer record on the same dt
        and seed starts with the shorter one, and the draws do not depend on sigma.
        """
        t = _times(t)
        if t.size == 0:
            return np.zeros((0, 3))
        dt = _uniform_step(t)
        q = math.pi / dt
        z0 = rng.standard_normal((3, 2))
        noise = rng.standard_normal((t.size, 3)) * math.sqrt(q)
        out = np.zeros((t.size, 3))
        for axis in range(3):
            if self.sigma[axis] == 0.0:
                continue  # exact zeros (the draws above were made all the same)
            ad, bd, cd, root = _discrete_filter(axis, self.scale_m[axis], self.speed_mps, dt)
            x0 = root @ z0[axis, : ad.shape[0]]
            out[:, axis] = self.sigma[axis] * (_simulate(ad, bd, x0, noise[:, axis]) @ cd)
        return out


# --------------------------------------------------------------------------- composite


@dataclass(frozen=True)
class CompositeWind:
    """Sum of wind components; `sample` calls each part in order with the same Generator.
    The shear (a function of altitude) is kept apart and added by the simulator."""

    parts: tuple = ()
    shear: ShearWind | None = None  # altitude-dependent part, not in `sample` (see module doc)

    def __post_init__(self):
        object.__setattr__(self, "parts", tuple(self.parts))

    def sample(self, t: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(len(t), 3) [m/s]: sum of parts' samples (zeros if there are no parts)."""
        t = _times(t)
        total = np.zeros((t.size, 3))
        for part in self.parts:
            total = total + part.sample(t, rng)
        return total

    def sample_along(self, t: np.ndarray, rng, distance: np.ndarray, heading: np.ndarray):
        """(len(t), 3) [m/s] along a flight plan's path: as `sample`, but each Dryden part
        frozen in space along the flown distance [m] (distance(t), increasing) and turned with
        the track heading [rad] (heading(t)); see the module docstring."""
        t = _times(t)
        total = np.zeros((t.size, 3))
        for part in self.parts:
            if isinstance(part, DrydenTurbulence):
                total = total + _along_path(part, t, rng, np.asarray(distance), np.asarray(heading))
            else:
                total = total + part.sample(t, rng)
        return total

    def psd(self, omega: np.ndarray) -> np.ndarray:
        """(len(omega), 3): sum of the stochastic parts' one-sided PSDs (deterministic parts add
        only DC/line content, not a continuous spectrum)."""
        omega = np.asarray(omega, dtype=float)
        total = np.zeros((omega.size, 3))
        for part in self.parts:
            if hasattr(part, "psd"):
                total = total + part.psd(omega)
        return total


def _along_path(turb: DrydenTurbulence, t, rng, distance, heading) -> np.ndarray:
    """Dryden record in path axes read at convected time tau = s / V0, rotated to NED."""
    dt = _uniform_step(t)
    tau = (distance - distance[0]) / turb.speed_mps + t[0]
    grid = t[0] + np.arange(int(math.ceil((tau[-1] - t[0]) / dt)) + 2) * dt
    rec = turb.sample(grid, rng)  # (longitudinal, lateral, vertical) along the path
    lon, lat, down = (np.interp(tau, grid, rec[:, k]) for k in range(3))
    c, s = np.cos(heading), np.sin(heading)
    return np.stack([c * lon - s * lat, s * lon + c * lat, down], axis=1)


# --------------------------------------------------------------------------- config


_WIND_KEYS = ("mean_mps", "step", "sinusoid", "turbulence", "one_minus_cosine", "ramp", "shear")
_GUST_KEYS = ("t0_s", "length_m", "amplitude_mps")
_RAMP_KEYS = ("t0_s", "t1_s", "delta_mps")
_SHEAR_KEYS = ("ref_altitude_m", "ref_mps", "exponent", "gradient_per_s")
_STEP_KEYS = ("t0_s", "delta_mps")
_SINUSOID_KEYS = ("period_s", "amplitude_mps")
_TURBULENCE_KEYS = ("sigma_mps", "scale_m", "intensity_mps")


def _block(cfg: Any, name: str, valid: tuple[str, ...]) -> Mapping:
    """cfg as a mapping whose keys are all in `valid`; ConfigError naming the key otherwise."""
    if not isinstance(cfg, Mapping):
        raise ConfigError(name, f"expected a mapping, got {cfg!r}")
    for key in cfg:
        if key not in valid:
            raise ConfigError(f"{name}.{key}", f"unknown key; valid keys are {', '.join(valid)}")
    return cfg


def _build_turbulence(
    cfg: Any, prefix: str, airspeed_mps: float, altitude_m: float
) -> DrydenTurbulence:
    cfg = _block(cfg, prefix.rstrip("."), _TURBULENCE_KEYS)
    if "intensity_mps" in cfg:
        for other in ("sigma_mps", "scale_m"):
            if other in cfg:
                raise ConfigError(
                    f"{prefix}{other}", "give either intensity_mps or sigma_mps + scale_m, not both"
                )
        sigma, scale = mil_low_altitude(
            config.number(cfg, "intensity_mps", prefix, lo=0.0), altitude_m
        )
        return DrydenTurbulence(tuple(sigma), tuple(scale), airspeed_mps)
    sigma = config.vector(cfg, "sigma_mps", 3, prefix, lo=0.0)
    scale = config.vector(cfg, "scale_m", 3, prefix, lo=0.0, strict_lo=True)
    return DrydenTurbulence(sigma, scale, airspeed_mps)


def _listed(cfg: Any, name: str) -> list[tuple[str, Any]]:
    """A mapping or a list of mappings as [(dotted name, mapping)]."""
    if isinstance(cfg, list | tuple):
        if not cfg:
            raise ConfigError(name, "expected a mapping or a non-empty list of mappings")
        return [(f"{name}[{i}]", item) for i, item in enumerate(cfg)]
    return [(name, cfg)]


def _build_gusts(cfg: Any, prefix: str, speed_at) -> list:
    out = []
    for name, item in _listed(cfg, prefix.rstrip(".")):
        item, sub = _block(item, name, _GUST_KEYS), name + "."
        t0 = config.number(item, "t0_s", sub)
        speed = float(speed_at(t0))
        if not speed > 0.0:
            raise ConfigError(sub + "t0_s", f"the reference speed at t0 must be > 0, got {speed}")
        out.append(
            OneMinusCosineGust(
                t0,
                config.positive(item, "length_m", sub),
                config.vector(item, "amplitude_mps", 3, sub),
                speed,
            )
        )
    return out


def _build_ramps(cfg: Any, prefix: str) -> list:
    out = []
    for name, item in _listed(cfg, prefix.rstrip(".")):
        item, sub = _block(item, name, _RAMP_KEYS), name + "."
        t0, t1 = config.number(item, "t0_s", sub), config.number(item, "t1_s", sub)
        if not t1 > t0:
            raise ConfigError(sub + "t1_s", f"must exceed t0_s = {t0}, got {t1}")
        out.append(RampWind(t0, t1, config.vector(item, "delta_mps", 3, sub)))
    return out


def _build_shear(cfg: Any, prefix: str) -> ShearWind:
    cfg = _block(cfg, prefix.rstrip("."), _SHEAR_KEYS)
    if ("exponent" in cfg) == ("gradient_per_s" in cfg):
        raise ConfigError(prefix + "exponent", "give exactly one of exponent, gradient_per_s")
    h_ref = config.positive(cfg, "ref_altitude_m", prefix)
    ref = config.vector(cfg, "ref_mps", 3, prefix)
    if "exponent" in cfg:
        return ShearWind(
            h_ref, ref, exponent=config.number(cfg, "exponent", prefix, lo=0.0, hi=1.0)
        )
    return ShearWind(h_ref, ref, gradient=config.vector(cfg, "gradient_per_s", 3, prefix))


def build_wind(
    cfg: Mapping | None,
    airspeed_mps: float,
    altitude_m: float,
    prefix: str = "case.wind.",
    speed_at=None,
) -> CompositeWind:
    """CompositeWind from a case's wind block (schema in the module docstring).

    airspeed_mps [m/s] is the turbulence convection speed (floored, see DrydenTurbulence);
    altitude_m [m] sets the MIL scales when turbulence gives only intensity_mps. speed_at(t) [m/s]
    is the reference ground speed that sets a 1-cosine gust's duration (default: airspeed_mps).
    Parts are in the fixed order steady, step, sinusoid, turbulence, gusts, ramps; the shear is
    kept apart. A DictConfig is accepted.
    """
    cfg = config.to_plain(cfg)
    if cfg is None:
        return CompositeWind(())
    cfg = _block(cfg, prefix.rstrip("."), _WIND_KEYS)
    parts: list = []
    if "mean_mps" in cfg:
        parts.append(SteadyWind(config.vector(cfg, "mean_mps", 3, prefix)))
    if "step" in cfg:
        sub = prefix + "step."
        step = _block(cfg["step"], sub.rstrip("."), _STEP_KEYS)
        parts.append(
            StepWind(config.number(step, "t0_s", sub), config.vector(step, "delta_mps", 3, sub))
        )
    if "sinusoid" in cfg:
        sub = prefix + "sinusoid."
        sin = _block(cfg["sinusoid"], sub.rstrip("."), _SINUSOID_KEYS)
        parts.append(
            SinusoidWind(
                config.positive(sin, "period_s", sub), config.vector(sin, "amplitude_mps", 3, sub)
            )
        )
    if "turbulence" in cfg:
        parts.append(
            _build_turbulence(cfg["turbulence"], prefix + "turbulence.", airspeed_mps, altitude_m)
        )
    if "one_minus_cosine" in cfg:
        speed_at = speed_at or (lambda t: airspeed_mps)
        parts += _build_gusts(cfg["one_minus_cosine"], prefix + "one_minus_cosine.", speed_at)
    if "ramp" in cfg:
        parts += _build_ramps(cfg["ramp"], prefix + "ramp.")
    shear = _build_shear(cfg["shear"], prefix + "shear.") if "shear" in cfg else None
    return CompositeWind(tuple(parts), shear)
