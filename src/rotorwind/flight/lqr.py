"""LQR stability augmentation with gain rescheduling (paper Eqs. 13-17, MODELING.md s.6).

The regulator acts on the nine states u..r; positions carry no weight (their integrator modes
make the 12-state Riccati problem unsolvable).  It therefore holds attitude and heading (psi is
weighted) and lets position and altitude drift.  The trim (x_ref, u_ref) stays the reference of
dx in u = u_ref - Gamma dx; only Gamma is recomputed, at the current state and controls, when a
state moves more than `threshold` of its reference value from the last linearisation point.

With a flight plan (`flight.plan.PlanReference`) the reference itself moves: `set_time(t)`
takes (x_ref, u_ref) from the plan's ramped trims before each evaluation of the law, and the same
drift rule reschedules Gamma along the way (the plan moves the state, the state triggers the
refresh). Without a plan `set_time` does nothing and the law is the paper's fixed-trim one.
"""

from __future__ import annotations

import math
import operator
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_continuous_are

from .. import config
from ..vehicle.dynamics import VehicleModel
from ..vehicle.linear import linearise_fd
from ..vehicle.trim import Trim

N_REG = 9  # regulated states u..r


@dataclass(frozen=True)
class LQRConfig:
    q_diag: tuple  # 9 state weights (paper: 0, 1/V_ref, 1/V_ref, 1 x 6)
    r_diag: tuple  # 4 control weights (paper: 1)
    threshold: float  # relative drift that triggers a gain refresh (paper: 0.10)
    rate_ref_factor: float  # rate reference = factor * V_f / D (paper: 0.01)

    @classmethod
    def from_config(cls, cfg, speed_ref: float, prefix: str = "controller.") -> LQRConfig:
        cfg = config.to_plain(cfg)
        qv = 1.0 / max(speed_ref, 1.0)  # paper: Q_v = Q_w = 1/V_REF
        q = (
            config.number(cfg, "q_u", prefix, lo=0.0),
            qv * config.number(cfg, "q_vw_times_vref", prefix, lo=0.0),
            qv * config.number(cfg, "q_vw_times_vref", prefix, lo=0.0),
            *config.vector(cfg, "q_angles_rates", 6, prefix, lo=0.0),
        )
        return cls(
            q_diag=q,
            r_diag=config.vector(cfg, "r_controls", 4, prefix, lo=0.0, strict_lo=True),
            threshold=config.number(cfg, "reschedule_threshold", prefix, lo=0.0, strict_lo=True),
            rate_ref_factor=config.positive(cfg, "rate_ref_factor", prefix),
        )


def lqr_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray) -> np.ndarray:
    """Gamma = R^-1 B^T M with M from the continuous algebraic Riccati equation (Eq. 16)."""
    M = solve_continuous_are(A, B, Q, R)
    return np.linalg.solve(R, B.T @ M)


class StabilityAugmentation:
    """u = u_ref - Gamma (x - x_ref) on the nine states u..r, Gamma rescheduled on drift."""

    def __init__(self, model: VehicleModel, trim: Trim, cfg: LQRConfig, reference=None):
        self.model, self.trim, self.cfg = model, trim, cfg
        self.reference = reference  # None: fixed trim; else PlanReference (at(t) -> x, u)
        self.x_ref = np.asarray(trim.state[:N_REG])
        self.u_ref = np.asarray(trim.controls)
        vf = float(trim.aux["Vf"])
        self.scale = np.array(
            [vf] * 3 + [math.pi / 2] * 3 + [cfg.rate_ref_factor * vf / model.params.diameter] * 3
        )
        self.Q, self.R = np.diag(cfg.q_diag), np.diag(cfg.r_diag)
        self.refreshes = 0
        self._design(trim.state, trim.controls)
        self.refreshes = 0  # the initial design is not a refresh

    def _design(self, x, u, w=(0.0, 0.0, 0.0)):
        lin = linearise_fd(self.model, x, u, w)
        self.A, self.B = lin.A[:N_REG, :N_REG], lin.B[:N_REG]
        self.gain = lqr_gain(self.A, self.B, self.Q, self.R)
        self.x_lin = np.asarray(x[:N_REG], dtype=float)
        self._drift_ref = None  # the drift test's float copy of x_lin is rebuilt
        self.refreshes += 1

    def set_time(self, t: float) -> None:
        """Move (x_ref, u_ref) to the plan's reference at t [s] (no-op without a plan)."""
        if self.reference is not None:
            self.x_ref, self.u_ref = self.reference.at(t)

    def closed_loop_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A - self.B @ self.gain)

    def open_loop_eigenvalues(self) -> np.ndarray:
        return np.linalg.eigvals(self.A)

    def _rows(self):
        """(Gamma's rows, x_ref, u_ref) as float tuples for the law, rebuilt when one of the
        three arrays was replaced (a redesign, a plan's set_time)."""
        src = self.__dict__.get("_law_src")
        if (
            src is None
            or src[0] is not self.gain
            or src[1] is not self.x_ref
            or (src[2] is not self.u_ref)
        ):
            self._law_src = (self.gain, self.x_ref, self.u_ref)
            self._law_rows = (
                tuple(tuple(r) for r in np.asarray(self.gain, dtype=float).tolist()),
                tuple(np.asarray(self.x_ref, dtype=float).tolist()),
                tuple(np.asarray(self.u_ref, dtype=float).tolist()),
            )
        return self._law_rows

    def law(self, x) -> tuple:
        """u = u_ref - Gamma (x - x_ref) with the current Gamma (no rescheduling); on floats
        (a 4x9 product in numpy costs more in call overhead than in arithmetic)."""
        (g0, g1, g2, g3), xr, (u0, u1, u2, u3) = self._rows()
        dx = list(map(operator.sub, x[:N_REG], xr))
        mul = operator.mul
        return (
            u0 - sum(map(mul, g0, dx)),
            u1 - sum(map(mul, g1, dx)),
            u2 - sum(map(mul, g2, dx)),
            u3 - sum(map(mul, g3, dx)),
        )

    def __call__(self, x) -> tuple:
        """Controls for state x (12 components); refreshes Gamma first when x drifted too far
        from the last design point."""
        xl, sc = self.__dict__.get("_drift_ref") or self._drift()
        drift = max(abs(a - b) / c for a, b, c in zip(x[:N_REG], xl, sc, strict=True))
        if drift > self.cfg.threshold:  # the design point's controls as before (numpy)
            u = self.u_ref - self.gain @ (np.asarray(x[:N_REG], dtype=float) - self.x_ref)
            self._design(x, tuple(u))
        return self.law(x)

    def _drift(self):
        """(x_lin, scale) as float tuples for the drift test (x_lin changes at each design)."""
        self._drift_ref = (tuple(self.x_lin.tolist()), tuple(self.scale.tolist()))
        return self._drift_ref
