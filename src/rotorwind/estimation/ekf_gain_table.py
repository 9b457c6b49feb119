"""The scheduled EKF's gain table: its (airspeed, altitude) grid, the bilinear lookup, and
the schedule variables (V, h) of an augmented state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import config
from ..errors import ConfigError, RotorwindError

OUT_OF_TABLE = ("clamp", "error")
SCHEDULE_KEYS = ("airspeed", "altitude")


@dataclass(frozen=True)
class ScheduleConfig:
    """Grid of the gain table and what to do outside it."""

    airspeed_nodes: tuple  # m/s, increasing
    altitude_nodes: tuple  # m, increasing
    out_of_table: str = "clamp"

    @classmethod
    def from_config(cls, cfg, prefix: str = "estimator.") -> ScheduleConfig:
        """Validated gain-table grid (airspeed nodes [m/s], altitude nodes [m]) from the `schedule`
        block; ConfigError names a bad key."""
        cfg = config.to_plain(cfg)
        sched = config.get(cfg, "schedule", prefix)
        p = prefix + "schedule."
        if not isinstance(sched, dict):
            raise ConfigError(prefix + "schedule", f"expected a mapping, got {sched!r}")
        policy = str(config.get(sched, "out_of_table", p))
        if policy not in OUT_OF_TABLE:
            raise ConfigError(p + "out_of_table", f"unknown {policy!r}; one of {OUT_OF_TABLE}")
        return cls(
            airspeed_nodes=_axis(sched, "airspeed_range_mps", "airspeed_nodes", p),
            altitude_nodes=_axis(sched, "altitude_range_m", "altitude_nodes", p),
            out_of_table=policy,
        )


def _axis(cfg, range_key, nodes_key, prefix):
    lo, hi = config.vector(cfg, range_key, 2, prefix, lo=0.0)
    if not hi > lo:
        raise ConfigError(prefix + range_key, f"need [low, high] with high > low, got {[lo, hi]}")
    n = config.get(cfg, nodes_key, prefix)
    if isinstance(n, bool) or not isinstance(n, int) or n < 2:
        raise ConfigError(prefix + nodes_key, f"expected an integer >= 2, got {n!r}")
    return tuple(float(v) for v in np.linspace(lo, hi, n))


class GainTable:
    """Arrays tabulated on a (V, h) grid, bilinear in between.

    values: name -> (nV, nh, ...) arrays.  `locate` finds the cell and the weights of points
    (clamped into the grid, with masks of the points that were outside); `interpolate` blends
    the four corners.  Exact at the nodes and for tables linear in (V, h) (to round-off).
    """

    def __init__(self, airspeed, altitude, values: dict):
        self.axes = (np.asarray(airspeed, dtype=float), np.asarray(altitude, dtype=float))
        for name, ax in zip(SCHEDULE_KEYS, self.axes, strict=True):
            if ax.ndim != 1 or ax.size < 2 or not (np.diff(ax) > 0).all():
                raise RotorwindError(f"gain table: {name} nodes must be >= 2 and increasing")
        shape = tuple(ax.size for ax in self.axes)
        for name, v in values.items():
            if v.shape[:2] != shape:
                raise RotorwindError(f"gain table: '{name}' is {v.shape[:2]}, grid {shape}")
        self.values = values

    def locate(self, V, h):
        """Corners and weights of points V, h (...,): (corners (..., 4) flat node indices,
        weights (..., 4), outside (2, ...) masks of the points beyond each axis' range, which
        get the edge value)."""
        cells, outside = [], []
        for ax, s in zip(self.axes, (V, h), strict=True):
            s = np.asarray(s, dtype=float)
            out = (s < ax[0]) | (s > ax[-1]) | ~np.isfinite(s)
            s = np.clip(np.nan_to_num(s, nan=ax[0]), ax[0], ax[-1])
            i = np.clip(np.searchsorted(ax, s, side="right") - 1, 0, ax.size - 2)
            cells.append((i, (s - ax[i]) / (ax[i + 1] - ax[i])))
            outside.append(out)
        (i, a), (j, b) = cells
        nh = self.axes[1].size
        corners = np.stack([i * nh + j, (i + 1) * nh + j, i * nh + j + 1, (i + 1) * nh + j + 1], -1)
        weights = np.stack([(1 - a) * (1 - b), a * (1 - b), (1 - a) * b, a * b], -1)
        return (corners, weights), np.stack(outside)

    def interpolate(self, name: str, cells):
        """values[name] at the located points: (..., *entry shape).  At a node the weights
        are (1, 0, 0, 0) (or a permutation), so the node's entry comes back exactly."""
        corners, weights = cells
        v = self.values[name]
        flat = v.reshape(v.shape[0] * v.shape[1], -1)
        out = np.einsum("...k,...kf->...f", weights, flat[corners])
        return out.reshape(*weights.shape[:-1], *v.shape[2:])


def schedule_variables(s: np.ndarray):
    """(V, h) of augmented states s (..., 15): airspeed |v - R_bi w| [m/s] relative to the
    estimated wind s[12:15] (NED), altitude -z [m]."""
    phi, th, psi = s[..., 3], s[..., 4], s[..., 5]
    cf, sf, ct, st, cp, sp = (
        np.cos(phi),
        np.sin(phi),
        np.cos(th),
        np.sin(th),
        np.cos(psi),
        np.sin(psi),
    )
    ug, vg, wg = s[..., 12], s[..., 13], s[..., 14]
    # R_ib^T w, R_ib body -> NED (3-2-1), as vehicle.dynamics.wind_in_body
    wb = (
        ct * cp * ug + ct * sp * vg - st * wg,
        (sf * st * cp - cf * sp) * ug + (sf * st * sp + cf * cp) * vg + sf * ct * wg,
        (cf * st * cp + sf * sp) * ug + (cf * st * sp - sf * cp) * vg + cf * ct * wg,
    )
    V = np.sqrt(sum((s[..., k] - wb[k]) ** 2 for k in range(3)))
    return V, -s[..., 11]
