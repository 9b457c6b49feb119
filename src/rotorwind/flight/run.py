"""From configs to a logged flight: trim, LQR, wind, closed-loop simulation, sensor noise."""

from __future__ import annotations

import contextlib
import json
import platform
from dataclasses import dataclass

import numpy as np
import scipy
import torch
from tqdm.auto import tqdm

from .. import __version__
from ..config import to_plain
from ..vehicle.dynamics import AnalyticLoads, VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.trim import Trim, trim_level
from .cases import Case
from .log import FlightLog
from .lqr import LQRConfig, StabilityAugmentation
from .plan import PlanLimits, PlanReference, build_reference, check_rates, parse_plan
from .sensors import SensorNoise
from .simulate import SimConfig, SimResult, simulate
from .wind import CompositeWind, DrydenTurbulence, build_wind


@dataclass
class Setup:
    """Everything a simulated flight is built from, validated at construction."""

    params: VehicleParams
    lqr: LQRConfig
    sim: SimConfig
    sensors: SensorNoise
    case: Case
    raw: dict  # the plain config, recorded in the log's meta
    plan: tuple | None = None  # parsed plan points (flight.plan.PlanPoint), None: level flight
    plan_limits: PlanLimits | None = None

    @classmethod
    def from_config(cls, cfg) -> Setup:
        """cfg: mapping with keys vehicle, controller, sim, sensors, case (a Hydra config)."""
        cfg = to_plain(cfg)
        case = Case.from_config(cfg.get("case"))
        sim = SimConfig.from_config(cfg.get("sim"))
        plan = limits = None
        if case.plan is not None:
            plan = parse_plan(case.plan)
            limits = PlanLimits.from_config((cfg.get("sim") or {}).get("plan"))
            check_rates(plan, limits, sim.airspeed_range[1])
        return cls(
            params=VehicleParams.from_config(cfg.get("vehicle")),
            lqr=LQRConfig.from_config(cfg.get("controller"), case.speed),
            sim=sim,
            sensors=SensorNoise.from_config(cfg.get("sensors")),
            case=case,
            raw={k: cfg.get(k) for k in ("vehicle", "controller", "sim", "sensors", "case")},
            plan=plan,
            plan_limits=limits,
        )


def versions() -> dict:
    """Versions of rotorwind, Python and the numerical libraries, for the run records."""
    return {
        "rotorwind": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "torch": torch.__version__,
    }


def initial_wind(case: Case) -> tuple:
    """The steady part of the wind at t = 0 (mean, step or sinusoid; no turbulence): the
    vehicle starts trimmed in it, so a mean wind does not start the flight with a transient."""
    steady = {k: v for k, v in case.wind.items() if k != "turbulence"}
    wind = build_wind(steady, case.speed, case.altitude)
    w = wind.sample(np.zeros(1), None)[0]
    if wind.shear is not None:  # at the start altitude
        w = w + np.asarray(wind.shear.at_altitude(case.altitude))
    return tuple(float(v) for v in w)


def plan_reference(setup: Setup, model: VehicleModel) -> PlanReference:
    """The plan's trims, flown in the steady wind at t = 0 sheared to the reference altitude
    (the controller knows the wind it starts in, as the level trim does, not later gusts)."""
    case = setup.case
    steady = {k: v for k, v in case.wind.items() if k not in ("turbulence", "shear")}
    w0 = build_wind(steady, case.speed, case.altitude).sample(np.zeros(1), None)[0]
    shear = build_wind({"shear": case.wind["shear"]} if "shear" in case.wind else {}, 1.0, 1.0)

    def wind_at(alt):
        s = shear.shear.at_altitude(alt) if shear.shear is not None else (0.0, 0.0, 0.0)
        return tuple(float(a + b) for a, b in zip(w0, s, strict=True))

    return build_reference(
        model, setup.plan, setup.plan_limits, case.altitude, wind_at, setup.sim.airspeed_range[1]
    )


def left_limit_correction(wind, n_steps: int, dt: float) -> np.ndarray:
    """(n_steps, 3): deterministic wind just before each step end minus at the step end.

    Nonzero only at a discontinuity (a step gust at t0): the RK4 stage that ends a step at t0
    must see the wind before the gust, or the state at t0 already feels it.  Turbulence is
    continuous, so only the deterministic parts are evaluated at the left limit.
    """
    steady = [p for p in wind.parts if not isinstance(p, DrydenTurbulence)]
    ends = np.arange(1, n_steps + 1) * dt
    if not steady:
        return np.zeros((n_steps, 3))
    part = CompositeWind(tuple(steady))
    return part.sample(np.nextafter(ends, -np.inf), None) - part.sample(ends, None)


@dataclass
class Flight:
    """One simulated flight: its log (SI units, NED), trim, stability augmentation, simulator result
    and flown plan."""

    log: FlightLog
    trim: Trim
    sas: StabilityAugmentation
    result: SimResult
    reference: PlanReference | None = None  # the flown plan, None for level flight


@dataclass
class FlightInputs:
    """What `simulate` gets for one setup (built by `prepare`), and the sensor-noise generator
    that `finish` draws the measurements from."""

    model: VehicleModel
    trim: Trim
    sas: StabilityAugmentation
    reference: PlanReference | None
    wind_half: np.ndarray  # (2 n_steps + 1, 3) NED [m/s]
    wind_left: np.ndarray  # (n_steps, 3)
    shear: object  # altitude [m] -> (3,) NED [m/s], or None
    n_steps: int
    sensor_rng: np.random.Generator


def prepare(setup: Setup) -> FlightInputs:
    """Trim, controller and wind of the setup's case: the inputs of its closed-loop flight."""
    case, sim = setup.case, setup.sim
    model = VehicleModel(setup.params, AnalyticLoads(setup.params))
    ref = speed_at = None
    if setup.plan is None:
        trim = trim_level(model, case.speed, case.altitude, wind=initial_wind(case))
    else:  # every trim of the plan first: a plan that cannot be flown stops here
        ref = plan_reference(setup, model)
        trim = ref.trims[0][0]
        speed_at = lambda t: float(ref.command([t])[0, 0])  # noqa: E731
    sas = StabilityAugmentation(model, trim, setup.lqr, reference=ref)
    wind_rng, sensor_rng = (
        np.random.default_rng(s) for s in np.random.SeedSequence(case.seed).spawn(2)
    )
    wind = build_wind(case.wind, case.speed, case.altitude, speed_at=speed_at)
    n_steps = round(case.duration / sim.dt)
    times, stride = sim.wind_times(n_steps)  # the record's grid does not depend on dt
    if ref is None:
        wind_half = wind.sample(times, wind_rng)[::stride]
    else:  # turbulence frozen along the plan's path (wind.py docstring)
        cmd = ref.command(times)
        distance = np.concatenate(
            [[0.0], np.cumsum(0.5 * (cmd[1:, 0] + cmd[:-1, 0]) * np.diff(times))]
        )
        wind_half = wind.sample_along(times, wind_rng, distance, cmd[:, 1])[::stride]
    wind_left = wind_half[2::2] + left_limit_correction(wind, n_steps, sim.dt)
    shear = None if wind.shear is None else wind.shear.at_altitude
    return FlightInputs(model, trim, sas, ref, wind_half, wind_left, shear, n_steps, sensor_rng)


# Flights flown elsewhere (the batched simulator) for setups that fly() would fly: the setup's
# config (Setup.raw) -> Flight, filled by `preflown` for the length of a block.
_PREFLOWN: dict = {}


def _setup_key(setup: Setup) -> str:
    return json.dumps(setup.raw, sort_keys=True, default=str)


@contextlib.contextmanager
def preflown(pairs):
    """Within the block, fly(setup) returns the given flight of each (setup, flight) pair
    instead of flying it again (e.g. a case's Monte-Carlo seeds flown together by
    `batch_simulate.fly_batch`); in this process only."""
    keys = []
    for setup, flight in pairs:
        keys.append(_setup_key(setup))
        _PREFLOWN[keys[-1]] = flight
    try:
        yield
    finally:
        for key in keys:
            _PREFLOWN.pop(key, None)


def fly(setup: Setup, progress: bool = True) -> Flight:
    """Simulate the setup's case under the LQR and return the noisy flight log (a flight given
    to `preflown` for this setup is returned as it is)."""
    if _PREFLOWN and (hit := _PREFLOWN.get(_setup_key(setup))) is not None:
        return hit
    inp = prepare(setup)
    with tqdm(
        total=inp.n_steps,
        desc=f"simulate {setup.case.name}",
        unit="step",
        disable=not progress,
        mininterval=0.5,
        leave=False,
    ) as bar:
        result = simulate(
            inp.model,
            inp.sas,
            inp.wind_half,
            inp.trim.state,
            inp.n_steps,
            setup.sim,
            progress=lambda n: bar.update(n - bar.n) if n % 500 == 0 else None,
            wind_left=inp.wind_left,
            shear=inp.shear,
        )
    return finish(setup, inp, result)


def finish(setup: Setup, inp: FlightInputs, result: SimResult) -> Flight:
    """The flight of `prepare`'s inputs from its simulator result: sensor noise and the log."""
    case, sim, ref = setup.case, setup.sim, inp.reference
    state_meas, accel_meas = setup.sensors.measure(result.state, result.accel, inp.sensor_rng)
    meta = {
        "case": case.name,
        "seed": case.seed,
        "config": setup.raw,
        "versions": versions(),
        "vehicle_digest": setup.params.digest(),
        "log_rate_hz": 1.0 / (sim.dt * sim.log_every),
    }
    if ref is not None:
        meta["plan"] = ref.as_meta()
    log = FlightLog(
        t=result.t,
        state=state_meas,
        accel=accel_meas,
        controls=result.controls,
        state_true=result.state,
        state_dot_true=result.state_dot,
        accel_true=result.accel,
        wind_true=result.wind,
        meta=meta,
    )
    return Flight(log.validate(), inp.trim, inp.sas, result, ref)
