"""The interface the network vehicle model reads its coefficients through.

Two implementations: `NetworkCoefficientSet` (the trained networks, what the estimators use by
default, in `surrogate.export`) and `AnalyticCoefficientSet` (the analytic models behind the same
interface: an ablation that isolates the estimators from surrogate error).

The reference point (the 30 m/s level trim) only fixes the controls the rotor coefficients are
taken at (`controls_ref`, what the networks were trained at) and the constant derivatives the
paper's construction stored with them.  The estimators' model does not use those constants: it
schedules the controls, derivatives and a trim correction on each sample's airspeed and angle
of attack (`surrogate.schedule`, built from this set by `estimation.nn_model.NetworkLoads`), the
same schedule for both implementations.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import torch

from ..vehicle.coefficients import (
    rotor_coefficients,
    rotor_derivatives,
    shroud_coefficients,
    shroud_rate_derivatives,
)
from ..vehicle.dynamics import AnalyticLoads, VehicleModel
from ..vehicle.params import VehicleParams
from ..vehicle.trim import trim_level

# The paper's training boxes (MODELING.md s.5): alpha in (-90, 90) deg, k in (0, 2), gamma in
# (-0.5, 0.5).  Radians inside.
DEFAULT_BOX = {"alpha": (-math.pi / 2, math.pi / 2), "k": (0.0, 2.0), "gamma": (-0.5, 0.5)}


class CoefficientSet(Protocol):
    """Zero-rate wind-frame coefficients plus constant derivatives, all float64 torch."""

    vehicle_digest: str
    controls_ref: torch.Tensor  # (4,) rad: the rotor networks' reference controls
    # at the reference point (the paper's constants; the estimators schedule their own):
    rotor_rate_derivatives: torch.Tensor  # (6, 3) per (p, q, r) / Omega
    rotor_control_derivatives: torch.Tensor  # (6, 4) per rad of (dA, dB, dC, dP)
    shroud_rate_derivatives: torch.Tensor  # (6, 3) per (p, q, r) D / (2 V_f)
    box: dict  # name -> (lo, hi)

    # (..., 6); `outputs`: indices the caller will read (others may come back 0), None = all
    def shroud(self, alpha: torch.Tensor, k: torch.Tensor, outputs=None) -> torch.Tensor: ...

    def rotor(self, alpha: torch.Tensor, gamma: torch.Tensor, outputs=None) -> torch.Tensor: ...


@dataclass(frozen=True)
class OperatingPoint:
    """Where the rotor's reference controls and constant derivatives are taken."""

    speed: float  # m/s, level-flight trim speed
    altitude: float  # m
    alpha: float  # rad
    gamma: float  # -
    controls: tuple  # rad


def reference_point(P: VehicleParams, speed: float = 30.0, altitude: float = 100.0):
    """The 30 m/s level trim of the analytic model: the paper's flight condition, where the rotor
    networks' reference controls are taken (the schedule's 30 m/s level node is this trim)."""
    tr = trim_level(VehicleModel(P, AnalyticLoads(P)), speed, altitude)
    return OperatingPoint(
        speed, altitude, float(tr.aux["alpha"]), float(tr.aux["gamma"]), tr.controls
    )


class AnalyticCoefficientSet:
    """The analytic models behind the CoefficientSet interface (no surrogate error)."""

    def __init__(self, P: VehicleParams, op: OperatingPoint | None = None):
        self.params = P
        self.op = op or reference_point(P)
        self.vehicle_digest = P.digest()
        self.box = dict(DEFAULT_BOX)
        self.controls_ref = torch.tensor(self.op.controls, dtype=torch.float64)
        rate, ctrl = rotor_derivatives(self.op.alpha, self.op.gamma, self.op.controls, P)
        self.rotor_rate_derivatives = torch.as_tensor(rate)
        self.rotor_control_derivatives = torch.as_tensor(ctrl)
        self.shroud_rate_derivatives = torch.as_tensor(np.asarray(shroud_rate_derivatives(P)))

    def shroud(self, alpha, k, outputs=None):  # the analytic model computes all six at once
        return shroud_coefficients(alpha, k, self.params)

    def rotor(self, alpha, gamma, outputs=None):
        return rotor_coefficients(alpha, gamma, list(self.controls_ref.unbind()), self.params)
