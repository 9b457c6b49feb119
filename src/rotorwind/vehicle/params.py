"""Vehicle parameters as a frozen dataclass, built and validated from `conf/vehicle/*.yaml`."""

from __future__ import annotations

import functools
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from .. import config
from ..constants import DEG


@dataclass(frozen=True)
class RotorParams:
    radius: float  # m
    omega: float  # rad/s
    blades: int
    chord: float  # m
    lift_slope: float  # 1/rad
    profile_drag: float  # -
    twist: float  # rad
    x0: float  # root cut-out / R
    hub_z_upper: float  # m (body z, down)
    hub_z_lower: float  # m
    vrs_min_inflow: float  # -
    newton_iterations: int

    @functools.cached_property
    def blade_constants(self):
        """Span integrals of the blade-element model, computed once per parameter set."""
        from .rotor import BladeConstants

        return BladeConstants.of(self)

    @property
    def tip_speed(self) -> float:
        return self.omega * self.radius

    @property
    def disc_area(self) -> float:
        return math.pi * self.radius**2

    @property
    def solidity(self) -> float:
        return self.blades * self.chord / (math.pi * self.radius)


@dataclass(frozen=True)
class ShroudParams:
    k_chi: float
    f_x: float  # m^2
    f_z: float  # m^2
    h_m: float  # m
    K_M: float
    Cl_p: float
    Cm_q: float
    Cn_r: float


@dataclass(frozen=True)
class VehicleParams:
    mass: float  # kg
    inertia: tuple[float, float, float]  # kg m^2
    rho: float  # kg/m^3
    diameter: float  # m (shroud D)
    rotor: RotorParams
    shroud: ShroudParams

    @property
    def area(self) -> float:
        """Reference surface S = pi D^2 / 4."""
        return math.pi * self.diameter**2 / 4

    def digest(self) -> str:
        """Stable hash of every parameter: checkpoints record the vehicle they were trained on."""
        blob = json.dumps(asdict(self), sort_keys=True).encode()  # fields only, no caches
        return hashlib.sha256(blob).hexdigest()[:16]

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str = "vehicle.") -> VehicleParams:
        cfg = config.to_plain(cfg)
        r = config.get(cfg, "rotor", prefix)
        s = config.get(cfg, "shroud", prefix)
        rp, sp = prefix + "rotor.", prefix + "shroud."
        radius = config.positive(r, "radius_m", rp)
        rotor = RotorParams(
            radius=radius,
            omega=config.positive(r, "omega_radps", rp),
            blades=int(config.number(r, "blades", rp, lo=1)),
            chord=config.positive(r, "chord_m", rp),
            lift_slope=config.positive(r, "lift_slope_per_rad", rp),
            profile_drag=config.number(r, "profile_drag", rp, lo=0.0),
            twist=config.number(r, "twist_deg", rp, lo=-45, hi=45) * DEG,
            x0=config.number(r, "root_cutout_m", rp, lo=0.0, hi=0.9 * radius) / radius,
            hub_z_upper=config.number(r, "hub_z_upper_m", rp),
            hub_z_lower=config.number(r, "hub_z_lower_m", rp),
            vrs_min_inflow=config.positive(r, "vrs_min_inflow", rp),
            newton_iterations=int(config.number(r, "newton_iterations", rp, lo=1, hi=100)),
        )
        shroud = ShroudParams(
            k_chi=config.number(s, "k_chi", sp, lo=0.0),
            f_x=config.number(s, "f_x_m2", sp, lo=0.0),
            f_z=config.number(s, "f_z_m2", sp, lo=0.0),
            h_m=config.number(s, "h_m_m", sp),
            K_M=config.number(s, "K_M", sp),
            Cl_p=config.number(s, "Cl_p", sp, hi=0.0),
            Cm_q=config.number(s, "Cm_q", sp, hi=0.0),
            Cn_r=config.number(s, "Cn_r", sp, hi=0.0),
        )
        return cls(
            mass=config.positive(cfg, "mass_kg", prefix),
            inertia=config.vector(cfg, "inertia_kgm2", 3, prefix, lo=0.0, strict_lo=True),
            rho=config.positive(cfg, "air_density_kgm3", prefix),
            diameter=config.positive(cfg, "shroud_diameter_m", prefix),
            rotor=rotor,
            shroud=shroud,
        )


def default_vehicle() -> VehicleParams:
    """The shipped vehicle config, for tests and library users without Hydra."""
    import yaml

    from ..paths import CONF_DIR

    with open(CONF_DIR / "vehicle" / "shrouded_fan.yaml") as fh:
        return VehicleParams.from_config(yaml.safe_load(fh))
