"""What every estimator takes and returns: flight logs in, `WindEstimate` out.

Batches: a list of logs with the same time axis is stacked to (B, N, ...) tensors and estimated
in one call; a single log is a batch of one.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from ..atomic import atomic_write
from ..errors import LogFormatError
from ..flight.log import FlightLog

FORMAT = "rotorwind.windestimate/1"


@dataclass
class WindEstimate:
    """Estimated wind of one flight.

    t (N,) [s]; wind (N, 3) NED [m/s]; covered (N,) bool: samples whose measurements were used
    (False inside dropouts, where the estimate is held or predicted); diagnostics: residual
    norms, refresh count, envelope warnings, wall time...; config: the estimator's settings.
    """

    estimator: str
    t: np.ndarray
    wind: np.ndarray
    covered: np.ndarray
    diagnostics: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)  # name -> (N, ...) arrays, e.g. wind covariance

    def save(self, path) -> Path:
        meta = json.dumps(
            {"estimator": self.estimator, "diagnostics": self.diagnostics, "config": self.config},
            default=_plain,
        )
        arrays = {
            "t": self.t,
            "wind": self.wind,
            "covered": self.covered,
            **{f"extra_{k}": v for k, v in self.extra.items()},
        }
        return atomic_write(
            path, lambda fh: np.savez(fh, meta=np.array(meta), format=np.array(FORMAT), **arrays)
        )

    @classmethod
    def load(cls, path) -> WindEstimate:
        with np.load(path, allow_pickle=False) as data:
            entries = {k: data[k] for k in data.files}
        if str(entries.get("format", "")) != FORMAT:
            raise LogFormatError(f"{path}: not a rotorwind wind estimate")
        meta = json.loads(str(entries["meta"]))
        extra = {k[6:]: v for k, v in entries.items() if k.startswith("extra_")}
        return cls(
            meta["estimator"],
            entries["t"],
            entries["wind"],
            entries["covered"],
            meta["diagnostics"],
            meta["config"],
            extra,
        )


def _plain(obj):
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(type(obj).__name__)


@dataclass
class Batch:
    """Stacked inputs of B flights on one time axis (float64 torch)."""

    t: np.ndarray  # (N,)
    dt: float
    # (B, N, m): an expanded (stride-0) view where all flights share one array (`stack_logs`)
    state: torch.Tensor  # (B, N, 12) state the model is evaluated at
    controls: torch.Tensor  # (B, N, 4)
    meas: torch.Tensor  # (B, N, m) the measurement each estimator fits
    valid: torch.Tensor  # (B, N) bool: all of the sample's inputs finite
    x0: torch.Tensor | None = None  # (B, 12) known initial state (EKF: x_e(0) = x(0)), if any


def _field(log: FlightLog, name: str) -> np.ndarray:
    value = getattr(log, name)
    if value is None:
        raise LogFormatError(f"the estimator needs field '{name}', which this log does not have")
    return value


def stack_logs(
    logs,
    state_field: str,
    meas_field: str,
    max_step_jitter: float = 1e-6,
    initial_field: str | None = None,
) -> Batch:
    """Validate and stack logs; the time axis must be uniform and shared by all of them."""
    if isinstance(logs, FlightLog):
        logs = [logs]
    if not logs:
        raise LogFormatError("no flight log given")
    first = logs[0]
    for log in logs:  # t and meta shared with the first log (noisy copies): checked once
        shared = log is not first and log.t is first.t and log.meta is first.meta
        log.validate(allow_nan=True, time_and_meta=not shared)
    t = logs[0].t
    if t.size < 3:
        raise LogFormatError(f"field 't': need at least 3 samples, got {t.size}")
    steps = np.diff(t)
    dt = float(np.median(steps))
    bad = np.flatnonzero(np.abs(steps - dt) > max_step_jitter * max(dt, 1.0) + 1e-9)
    if bad.size:
        i = int(bad[0])
        raise LogFormatError(
            f"field 't': non-uniform sampling at row {i + 1} (step {steps[i]:.6g} s, median "
            f"{dt:.6g} s); resample the log onto a uniform grid (see rotorwind.flight.logio)"
        )
    for j, log in enumerate(logs[1:], 1):
        if log.t is not t and (log.t.shape != t.shape or not np.allclose(log.t, t, 0, 1e-9)):
            raise LogFormatError(f"batched logs must share one time axis; log {j} differs")

    fields = [_stacked([_field(log, name) for log in logs]) for name in (state_field, "controls")]
    fields.append(_stacked([_field(log, meas_field) for log in logs]))
    valid = np.ones((len(logs), t.size), dtype=bool)
    for a in fields:
        valid &= _finite_rows(a)
    state, controls, meas = (_tensor(a, len(logs)) for a in fields)
    x0 = None
    if initial_field is not None and all(getattr(lg, initial_field) is not None for lg in logs):
        x0 = torch.from_numpy(
            np.stack([getattr(lg, initial_field)[0] for lg in logs]).astype(float)
        )
    return Batch(t.copy(), dt, state, controls, meas, torch.from_numpy(valid), x0)


def _stacked(arrays: list[np.ndarray]) -> np.ndarray:
    """(B, N, m) float64 of the logs' (N, m) arrays, or the one (1, N, m) array that all of
    them are (noisy copies of one flight share their true state and controls: not copied;
    expanded views refuse in-place writes, so the logs' arrays cannot be changed through it)."""
    first = arrays[0]
    if len(arrays) > 1 and all(a is first for a in arrays):
        one = np.asarray(first, dtype=float)
        # torch shares a writable array's memory; a read-only one (a loaded log) is copied
        return (one if one.flags.writeable else one.copy())[None]
    return np.stack(arrays).astype(float, copy=False)


def _tensor(a: np.ndarray, B: int) -> torch.Tensor:
    """The batch's (B, N, m) tensor of a `_stacked` array: one shared (1, N, m) array as an
    expanded view (stride 0 over the flights; every estimator reads the batch through
    `hold_last` or `vt_kernel.held_time_major`, which copy)."""
    return torch.from_numpy(a).expand(B, -1, -1)


def _finite_rows(a: np.ndarray) -> np.ndarray:
    """(B, N) whether each sample's row of a (B, N, m) array is all finite.  A row's sum is
    finite only if every entry is (NaN and inf propagate); the few rows whose sum is not
    (a dropout, or an overflowing sum) are checked entry by entry.  One BLAS pass: 0.1 s at
    1000 x 5001 x 12, where an element-wise isfinite and a row reduction took 1.1 s."""
    B, N, m = a.shape
    with np.errstate(over="ignore", invalid="ignore"):  # an overflowing sum is checked below
        ok = np.isfinite(a.reshape(B * N, m) @ np.ones(m)).reshape(B, N)
    bad = ~ok
    if bad.any():
        ok[bad] = np.isfinite(a[bad]).all(-1)
    return ok


def hold_last(x: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Replace invalid samples (B, N, m) by the last valid one (first valid one at the start)."""
    B, N = valid.shape
    idx = torch.where(valid, torch.arange(N).expand(B, N), torch.zeros(B, N, dtype=torch.long))
    idx = torch.cummax(idx, dim=1).values
    first = valid.float().argmax(dim=1, keepdim=True)
    idx = torch.where(valid.cumsum(1) == 0, first, idx)
    filled = torch.gather(x, 1, idx.unsqueeze(-1).expand(-1, -1, x.shape[-1]))
    return torch.nan_to_num(filled)


def envelope_counter(model):
    """The network model's out-of-box counter, reset for a new run (None for other models)."""
    env = getattr(model.loads, "envelope", None)
    if env is not None:
        env.reset()
    return env


def finish(
    name: str,
    b: Batch,
    wind: np.ndarray,
    wall: float,
    env,
    config: dict,
    per_flight: list[dict],
    shared: dict,
    extra: list[dict] | None = None,
):
    """One WindEstimate per flight of the batch, with the diagnostics both estimators share
    (wall time, batch size, out-of-box counts; warns once when there were any)."""
    if env is not None:
        env.warn_if_needed(name.upper())
    envelope = dict(env.outside) if env is not None else {}
    valid = b.valid.numpy()
    return [
        WindEstimate(
            name,
            b.t,
            wind[i],
            valid[i],
            diagnostics={
                "wall_time_s": wall,
                "batch_size": len(wind),
                **per_flight[i],
                "envelope_outside": envelope,
                **shared,
            },
            config=config,
            extra={} if extra is None else extra[i],
        )
        for i in range(len(wind))
    ]
