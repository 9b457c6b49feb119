"""Training data for the twelve coefficient networks (MODELING.md s.5, issue #3).

Shroud: C_x..C_n(alpha, k) at zero rates.  Rotor: C_xT..C_nT(alpha, gamma) at zero rates and at
the reference controls, which are the controls of the analytic model's 30 m/s level trim
(`coefficient_set.reference_point`).  Pairs are drawn uniformly on each box; besides the training
set there are a validation set (early stopping and per-network model selection), a held-out test
set and a dense grid that training and selection never see.

gamma = V / (Omega R).  A negative gamma is the same flow with the velocity reversed:
(u_r, w_r) = gamma Omega R (cos alpha, sin alpha), i.e. flight backwards with the opposite
vertical component (see `vehicle.coefficients`).  The run-time models use gamma >= 0 with the
sideslip rotation, so the gamma < 0 half of the box is only there because the paper's box has it.

Zero by symmetry: for this axisymmetric vehicle the shroud's Cy, Cl, Cn and the rotor's CyT are
identically zero at zero sideslip.  That is detected from the data (max |y| below `zero_tol`),
not from a list; such a network gets out_mean = out_std = 0 and returns exactly 0.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import torch

from .. import config
from ..constants import DEG
from ..errors import ConfigError
from ..vehicle.coefficients import (
    ROTOR_NAMES,
    SHROUD_NAMES,
    rotor_coefficients,
    rotor_derivatives,
    shroud_coefficients,
    shroud_rate_derivatives,
)
from ..vehicle.params import VehicleParams
from .coefficient_set import OperatingPoint, reference_point

GROUPS = ("shroud", "rotor")
GROUP_NAMES = {"shroud": SHROUD_NAMES, "rotor": ROTOR_NAMES}
GROUP_INPUTS = {"shroud": ("alpha", "k"), "rotor": ("alpha", "gamma")}
NAMES = SHROUD_NAMES + ROTOR_NAMES  # network order in every stacked tensor
GROUP_SLICE = {"shroud": slice(0, 6), "rotor": slice(6, 12)}
SPLITS = ("train", "val", "test", "grid")
_SEED_CODE = {
    ("train", "shroud"): 1,
    ("train", "rotor"): 2,
    ("val", "shroud"): 3,
    ("val", "rotor"): 4,
    ("test", "shroud"): 5,
    ("test", "rotor"): 6,
}


@dataclass(frozen=True)
class NearOp:
    """The region around the reference point where the estimators fly (error report only)."""

    alpha_halfwidth: float  # rad, around op.alpha
    k: tuple[float, float]  # -
    gamma_halfwidth: float  # -, around op.gamma

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str) -> NearOp:
        k = config.vector(cfg, "k", 2, prefix, lo=0.0)
        if not k[0] < k[1]:
            raise ConfigError(f"{prefix}k", f"expected lo < hi, got {list(k)}")
        return cls(
            alpha_halfwidth=config.number(
                cfg, "alpha_halfwidth_deg", prefix, lo=0.0, hi=90.0, strict_lo=True
            )
            * DEG,
            k=k,
            gamma_halfwidth=config.number(cfg, "gamma_halfwidth", prefix, lo=0.0, strict_lo=True),
        )


@dataclass(frozen=True)
class DataSpec:
    """Validated `data` config group."""

    seed: int
    n_train: int
    n_val: int
    n_test: int
    grid_points: int
    box: dict  # "alpha" (rad) / "k" / "gamma" -> (lo, hi)
    ref_speed: float  # m/s
    ref_altitude: float  # m
    derivative_step: float  # -
    zero_tol: float  # -
    convergence_check: bool
    near_op: NearOp

    @classmethod
    def from_config(cls, cfg: Mapping, prefix: str = "data.") -> DataSpec:
        cfg = config.to_plain(cfg)
        if not isinstance(cfg, Mapping):
            raise ConfigError(prefix.rstrip("."), f"expected a mapping, got {cfg!r}")
        box_cfg = config.get(cfg, "box", prefix)
        bp = f"{prefix}box."
        box = {
            "alpha": _interval(box_cfg, "alpha_deg", bp, -90.0, 90.0, DEG),
            "k": _interval(box_cfg, "k", bp, 0.0, None, 1.0),
            "gamma": _interval(box_cfg, "gamma", bp, -1.0, 1.0, 1.0),
        }
        ref = config.get(cfg, "reference", prefix)
        rp = f"{prefix}reference."
        check = config.get(cfg, "convergence_check", prefix)
        if not isinstance(check, bool):
            raise ConfigError(f"{prefix}convergence_check", f"expected true/false, got {check!r}")
        return cls(
            seed=_int(cfg, "seed", prefix, 0),
            n_train=_int(cfg, "n_train", prefix, 1),
            n_val=_int(cfg, "n_val", prefix, 1),
            n_test=_int(cfg, "n_test", prefix, 1),
            grid_points=_int(cfg, "grid_points", prefix, 2),
            box=box,
            ref_speed=config.positive(ref, "speed_mps", rp),
            ref_altitude=config.number(ref, "altitude_m", rp, lo=0.0),
            derivative_step=config.number(
                cfg, "derivative_step", prefix, lo=0.0, hi=1e-2, strict_lo=True
            ),
            zero_tol=config.number(cfg, "zero_tol", prefix, lo=0.0),
            convergence_check=check,
            near_op=NearOp.from_config(config.get(cfg, "near_op", prefix), f"{prefix}near_op."),
        )

    def group_box(self, group: str) -> tuple[tuple[float, float], tuple[float, float]]:
        return tuple(self.box[name] for name in GROUP_INPUTS[group])


def _int(cfg, key, prefix, lo):
    v = config.get(cfg, key, prefix)
    if isinstance(v, bool) or not isinstance(v, int) or v < lo:
        raise ConfigError(f"{prefix}{key}", f"expected an integer >= {lo}, got {v!r}")
    return v


def _interval(cfg, key, prefix, lo, hi, scale):
    a, b = config.vector(cfg, key, 2, prefix, lo=lo, hi=hi)
    if not a < b:
        raise ConfigError(f"{prefix}{key}", f"expected lo < hi, got {[a, b]}")
    return (a * scale, b * scale)


@dataclass(frozen=True)
class Derivatives:
    """The constant derivatives stored with the networks (MODELING.md s.5)."""

    controls_ref: torch.Tensor  # (4,) rad, the rotor networks' reference controls
    rotor_rate: torch.Tensor  # (6, 3) per (p, q, r) / Omega, at the reference point
    rotor_control: torch.Tensor  # (6, 4) per rad of (dA, dB, dC, dP), at the reference point
    shroud_rate: torch.Tensor  # (6, 3) per (p, q, r) D / (2 V_f); constant in (alpha, k) here


def compute_derivatives(P: VehicleParams, op: OperatingPoint, h: float) -> Derivatives:
    rate, ctrl = rotor_derivatives(op.alpha, op.gamma, op.controls, P, h=h)
    return Derivatives(
        controls_ref=torch.tensor(op.controls, dtype=torch.float64),
        rotor_rate=torch.as_tensor(np.asarray(rate), dtype=torch.float64),
        rotor_control=torch.as_tensor(np.asarray(ctrl), dtype=torch.float64),
        # The stand-in shroud model's rate terms do not depend on (alpha, k) (vehicle.shroud):
        # one matrix is the exact "(alpha, k)-dependent" derivative of this model.
        shroud_rate=torch.as_tensor(np.asarray(shroud_rate_derivatives(P)), dtype=torch.float64),
    )


class Analytic:
    """The analytic targets of one vehicle: group -> (n, 2) inputs -> (n, 6) coefficients."""

    def __init__(self, P: VehicleParams, controls_ref, check_convergence: bool = True):
        self.P = P
        self.controls = [torch.as_tensor(float(c), dtype=torch.float64) for c in controls_ref]
        self.check_convergence = check_convergence
        # One more inflow Newton iteration: where the result moves, the rotor model's inflow
        # has not converged (steep descent near the vortex-ring clip) and its output is noise.
        r = P.rotor
        self._P_more = dataclasses.replace(
            P, rotor=dataclasses.replace(r, newton_iterations=r.newton_iterations + 1)
        )

    def __call__(self, group: str, x: torch.Tensor) -> torch.Tensor:
        a, b = x[..., 0], x[..., 1]
        if group == "shroud":
            return shroud_coefficients(a, b, self.P)
        y = rotor_coefficients(a, b, self.controls, self.P)
        if self.check_convergence:
            y1 = rotor_coefficients(a, b, self.controls, self._P_more)
            bad = ((y - y1).abs() > 1e-10 * (1e-3 + y.abs())).any(-1)
            if bool(bad.any()):
                ab, gb = a[bad].abs(), b[bad].abs()
                raise ConfigError(
                    "data.box.gamma",
                    f"the analytic rotor model's inflow iteration does not converge at "
                    f"{int(bad.sum())} of {bad.numel()} points (|alpha| {ab.min() / DEG:.1f}.."
                    f"{ab.max() / DEG:.1f} deg, |gamma| {gb.min():.3f}..{gb.max():.3f}: steep "
                    "descent); no network can fit a coefficient that is not a function there. "
                    "Shrink the gamma box (docs/surrogates.md) or fix vehicle.rotor.solve_inflow",
                )
        return y


@dataclass
class Split:
    """One data split: physical inputs x (12, n, 2) and analytic targets y (12, n)."""

    x: torch.Tensor
    y: torch.Tensor

    @property
    def n(self) -> int:
        return self.x.shape[1]


@dataclass
class SurrogateData:
    """Everything training, export and the figures need, built once from a vehicle."""

    spec: DataSpec
    vehicle_digest: str
    op: OperatingPoint
    derivatives: Derivatives
    analytic: Analytic
    splits: dict  # name -> Split
    in_lo: torch.Tensor  # (12, 2)
    in_hi: torch.Tensor  # (12, 2)
    out_mean: torch.Tensor  # (12,)
    out_std: torch.Tensor  # (12,), 0 for the zero-by-symmetry networks
    zero: torch.Tensor  # (12,) bool

    @property
    def names(self) -> tuple[str, ...]:
        return NAMES

    @property
    def active(self) -> torch.Tensor:
        """Indices of the networks that are trained (not zero by symmetry)."""
        return torch.nonzero(~self.zero).flatten()

    def normalized(self, split: str, index: torch.Tensor | None = None):
        """(x_n (m, n, 2) in [-1, 1], z (m, n) standardised targets) of networks `index`."""
        s = self.splits[split]
        idx = self.active if index is None else index
        lo, hi = self.in_lo[idx, None, :], self.in_hi[idx, None, :]
        xn = (s.x[idx] - lo) * (2.0 / (hi - lo)) - 1.0
        std = self.out_std[idx, None]
        z = (s.y[idx] - self.out_mean[idx, None]) / torch.where(std > 0, std, 1.0)
        return xn.contiguous(), z.contiguous()


def uniform_box(n: int, box, generator: torch.Generator) -> torch.Tensor:
    """n points (n, 2) uniform on box ((lo0, hi0), (lo1, hi1))."""
    u = torch.rand(n, 2, generator=generator, dtype=torch.float64)
    lo = torch.tensor([box[0][0], box[1][0]], dtype=torch.float64)
    hi = torch.tensor([box[0][1], box[1][1]], dtype=torch.float64)
    return lo + u * (hi - lo)


def grid_box(n: int, box) -> torch.Tensor:
    """n x n grid (n*n, 2) over the box, edges included."""
    a = torch.linspace(box[0][0], box[0][1], n, dtype=torch.float64)
    b = torch.linspace(box[1][0], box[1][1], n, dtype=torch.float64)
    A, B = torch.meshgrid(a, b, indexing="ij")
    return torch.stack([A.reshape(-1), B.reshape(-1)], -1)


def stack_groups(per_group: Mapping) -> torch.Tensor:
    """{"shroud": (n, 2), "rotor": (n, 2)} -> (12, n, 2) inputs, one row per network."""
    return torch.cat([per_group[g].unsqueeze(0).expand(6, -1, -1) for g in GROUPS], 0)


def evaluate_split(analytic: Analytic, x_groups: Mapping) -> Split:
    y = torch.cat([analytic(g, x_groups[g]).T for g in GROUPS], 0)  # (12, n)
    return Split(stack_groups(x_groups).contiguous(), y.contiguous())


def sample_split(analytic, spec: DataSpec, split: str, n: int, seed: int | None = None) -> Split:
    xs = {}
    for g in GROUPS:
        code = _SEED_CODE[(split, g)]
        gen = torch.Generator().manual_seed((spec.seed if seed is None else seed) * 1009 + code)
        xs[g] = uniform_box(n, spec.group_box(g), gen)
    return evaluate_split(analytic, xs)


def build_data(P: VehicleParams, spec: DataSpec, op: OperatingPoint | None = None) -> SurrogateData:
    """Sample, evaluate and normalise every split; compute the stored derivatives."""
    op = op or reference_point(P, spec.ref_speed, spec.ref_altitude)
    analytic = Analytic(P, op.controls, spec.convergence_check)
    splits = {
        "train": sample_split(analytic, spec, "train", spec.n_train),
        "val": sample_split(analytic, spec, "val", spec.n_val),
        "test": sample_split(analytic, spec, "test", spec.n_test),
        "grid": evaluate_split(
            analytic, {g: grid_box(spec.grid_points, spec.group_box(g)) for g in GROUPS}
        ),
    }
    y = splits["train"].y
    zero = y.abs().amax(1) < spec.zero_tol if spec.zero_tol > 0 else y.abs().amax(1) == 0
    # The zero-by-symmetry rule must hold on every split, or the coefficient is not zero.
    for name, s in splits.items():
        if name != "train" and bool((s.y[zero].abs().amax(1) >= max(spec.zero_tol, 1e-300)).any()):
            raise ConfigError(
                "data.zero_tol",
                f"a coefficient zero on the training set is not "
                f"zero on the {name} set; lower zero_tol",
            )
    std = torch.where(zero, 0.0, y.std(1))
    mean = torch.where(zero, 0.0, y.mean(1))
    std = torch.where(~zero & (std == 0), 1.0, std)
    boxes = {g: spec.group_box(g) for g in GROUPS}
    in_lo = torch.tensor(
        [[b[0][0], b[1][0]] for g in GROUPS for b in [boxes[g]] * 6], dtype=torch.float64
    )
    in_hi = torch.tensor(
        [[b[0][1], b[1][1]] for g in GROUPS for b in [boxes[g]] * 6], dtype=torch.float64
    )
    return SurrogateData(
        spec=spec,
        vehicle_digest=P.digest(),
        op=op,
        derivatives=compute_derivatives(P, op, spec.derivative_step),
        analytic=analytic,
        splits=splits,
        in_lo=in_lo,
        in_hi=in_hi,
        out_mean=mean,
        out_std=std,
        zero=zero,
    )


def slice_inputs(box, n_alpha: int, fractions=(0.0, 0.25, 0.5, 0.75, 1.0)):
    """alpha (n_alpha,) across the box and the second input at `fractions` of its range."""
    alpha = torch.linspace(box[0][0], box[0][1], n_alpha, dtype=torch.float64)
    lo, hi = box[1]
    return alpha, [lo + f * (hi - lo) for f in fractions]
