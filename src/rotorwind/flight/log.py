"""The flight log: what a simulated or a real flight hands to the wind estimators.

A `FlightLog` holds N samples of float64 arrays:

- ``t`` (N,) [s], strictly increasing;
- ``state`` (N, 12) measured state (u, v, w [m/s], phi, theta, psi [rad], p, q, r [rad/s],
  x, y, z [m] NED, z down), the one the estimators see;
- ``accel`` (N, 3) measured body-axis specific force [m/s^2]: aerodynamic + rotor force / mass,
  gravity excluded (what an accelerometer reads);
- ``controls`` (N, 4) dA, dB, dC, dP [rad];
- optional truth, ``None`` when absent (a real flight): ``state_true`` (N, 12),
  ``state_dot_true`` (N, 12), ``accel_true`` (N, 3), ``wind_true`` (N, 3) NED [m/s];
- ``meta``: a JSON-serialisable dict (seed, case name, config, library versions, ...).

NaN policy: missing samples (sensor dropouts) are NaN; whether they are acceptable is the
estimator's decision, so `validate` rejects NaN unless ``allow_nan=True``.  Infinite values and a
non-finite time axis are always rejected.

On disk (.npz): one entry per present array, ``meta`` as a JSON string and ``format`` naming the
layout version.  `save` is atomic and `load` reads the arrays back bit for bit.
"""

from __future__ import annotations

import copy
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_write
from ..errors import LogFormatError
from ..vehicle.dynamics import CONTROL_NAMES, STATE_NAMES

FORMAT = "rotorwind.flightlog/1"
ACCEL_NAMES = ("ax", "ay", "az")
WIND_NAMES = ("ug", "vg", "wg")

REQUIRED_FIELDS = ("t", "state", "accel", "controls")
TRUTH_FIELDS = ("state_true", "state_dot_true", "accel_true", "wind_true")
ARRAY_FIELDS = REQUIRED_FIELDS + TRUTH_FIELDS

#: Column names of each 2-D field (used in error messages).
COLUMNS: dict[str, tuple[str, ...]] = {
    "state": STATE_NAMES,
    "accel": ACCEL_NAMES,
    "controls": CONTROL_NAMES,
    "state_true": STATE_NAMES,
    "state_dot_true": tuple(f"d{n}/dt" for n in STATE_NAMES),
    "accel_true": ACCEL_NAMES,
    "wind_true": WIND_NAMES,
}


def _as_float_array(name: str, value: Any) -> np.ndarray:
    """Any array-like -> float64 ndarray (no copy when it already is one)."""
    try:
        return np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise LogFormatError(f"field '{name}': cannot be read as float64 numbers ({exc})") from exc


def _first_bad(mask: np.ndarray) -> tuple[int, ...]:
    """Index of the first True entry of a boolean array (row-major)."""
    return tuple(int(i) for i in np.argwhere(mask)[0])


@dataclass(eq=False)
class FlightLog:
    """N samples of a flight: time, measured state/accelerometer/controls, optional truth.

    Shapes and units: see the module docstring.  Construction converts the arrays to float64
    but checks nothing; call `validate` (``load`` and ``save`` do so with ``allow_nan=True``).
    """

    t: np.ndarray
    state: np.ndarray
    accel: np.ndarray
    controls: np.ndarray
    state_true: np.ndarray | None = None
    state_dot_true: np.ndarray | None = None
    accel_true: np.ndarray | None = None
    wind_true: np.ndarray | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ARRAY_FIELDS:
            value = getattr(self, name)
            if value is None and name in TRUTH_FIELDS:
                continue
            if value is None:
                raise LogFormatError(f"field '{name}' is required, got None")
            setattr(self, name, _as_float_array(name, value))
        if self.meta is None:
            self.meta = {}

    # ----------------------------------------------------------------------------- properties
    @property
    def n(self) -> int:
        """Number of samples N."""
        return int(self.t.shape[0]) if self.t.ndim == 1 else 0

    @property
    def dt(self) -> float:
        """Median sample step [s] (needs at least 2 samples)."""
        if self.n < 2:
            raise LogFormatError(f"field 't': the step needs at least 2 samples, got {self.n}")
        return float(np.median(np.diff(self.t)))

    def arrays(self) -> dict[str, np.ndarray]:
        """The present array fields by name (required ones first)."""
        return {k: getattr(self, k) for k in ARRAY_FIELDS if getattr(self, k) is not None}

    # ----------------------------------------------------------------------------- validation
    def validate(self, allow_nan: bool = False, time_and_meta: bool = True) -> FlightLog:
        """Check shapes, the time axis and finiteness; return self.

        Raises LogFormatError naming the field and the first bad row/column.  ``allow_nan``
        lets NaN (dropouts) through in every array but ``t``; infinities are always errors.
        ``time_and_meta=False`` skips ``t`` and ``meta`` (a batch whose logs share those very
        objects checks them once: ~0.3 ms a log, a tenth of a 1000-flight batched VT).
        """
        if time_and_meta:
            self._check_time()
        for name, value in self.arrays().items():
            if name != "t":
                self._check_shape(name, value)
                self._check_finite(name, value, allow_nan)
        if time_and_meta:
            _meta_json(self.meta)
        return self

    def _check_time(self) -> None:
        t = self.t
        if t.ndim != 1:
            raise LogFormatError(f"field 't': expected shape (N,), got {t.shape}")
        if t.shape[0] < 2:
            raise LogFormatError(f"field 't': a flight log needs at least 2 samples, got {t.size}")
        bad = ~np.isfinite(t)
        if bad.any():
            (row,) = _first_bad(bad)
            raise LogFormatError(f"field 't': non-finite time {t[row]} at row {row}")
        step = np.diff(t)
        if (step <= 0).any():
            row = _first_bad(step <= 0)[0] + 1
            raise LogFormatError(
                f"field 't': not strictly increasing at row {row} "
                f"(t[{row}] = {t[row]!r} <= t[{row - 1}] = {t[row - 1]!r})"
            )

    def _check_shape(self, name: str, value: np.ndarray) -> None:
        expected = (self.n, len(COLUMNS[name]))
        if value.shape != expected:
            raise LogFormatError(
                f"field '{name}': expected shape {expected} (N = len(t)), got {value.shape}"
            )

    @staticmethod
    def _check_finite(name: str, value: np.ndarray, allow_nan: bool) -> None:
        bad = np.isinf(value) if allow_nan else ~np.isfinite(value)
        if bad.any():
            row, col = _first_bad(bad)
            raise LogFormatError(
                f"field '{name}': non-finite value {value[row, col]} at row {row}, "
                f"column {col} ({COLUMNS[name][col]})"
                + ("" if allow_nan else "; pass allow_nan=True if NaN marks dropouts")
            )

    # ----------------------------------------------------------------------------- slicing
    def slice(self, t0: float, t1: float) -> FlightLog:
        """Samples with t0 <= t <= t1 (copies); meta gains ``slice_s = [t0, t1]``."""
        if not t0 <= t1:
            raise LogFormatError(f"slice: expected t0 <= t1, got t0 = {t0}, t1 = {t1}")
        keep = (self.t >= t0) & (self.t <= t1)
        arrays = {k: v[keep].copy() for k, v in self.arrays().items()}
        meta = copy.deepcopy(self.meta)
        meta["slice_s"] = [float(t0), float(t1)]
        return FlightLog(**arrays, meta=meta)

    # ----------------------------------------------------------------------------- disk
    def save(self, path: str | os.PathLike) -> Path:
        """Write an .npz atomically (temp file in the same directory, then os.replace)."""
        path = Path(path)
        if path.suffix.lower() != ".npz":
            raise LogFormatError(
                f"FlightLog.save writes .npz, got '{path.suffix}'; "
                "use rotorwind.flight.logio.write_table for .csv/.parquet"
            )
        self.validate(allow_nan=True)
        entries = dict(self.arrays(), meta=np.array(_meta_json(self.meta)), format=np.array(FORMAT))
        atomic_write(path, lambda fh: np.savez(fh, **entries))
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> FlightLog:
        """Read an .npz written by `save`, bit for bit (no pickles)."""
        path = Path(path)
        try:
            data = np.load(path, allow_pickle=False)
        except FileNotFoundError:
            raise
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
            raise LogFormatError(f"{path}: not a readable .npz flight log ({exc})") from exc
        if not isinstance(data, np.lib.npyio.NpzFile):
            raise LogFormatError(f"{path}: a single .npy array, not an .npz flight log")
        try:
            with data:
                entries = {k: data[k] for k in data.files}
        except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as exc:
            raise LogFormatError(f"{path}: corrupt .npz flight log ({exc})") from exc
        return _from_entries(path, entries).validate(allow_nan=True)


def _from_entries(path: Path, entries: dict[str, np.ndarray]) -> FlightLog:
    """Build a FlightLog from the entries of an .npz file, checking names and layout version."""
    fmt = _string_entry(path, entries, "format")
    if fmt != FORMAT:
        raise LogFormatError(f"{path}: entry 'format' is {fmt!r}, expected {FORMAT!r}")
    meta = _parse_meta(path, _string_entry(path, entries, "meta"))
    missing = [k for k in REQUIRED_FIELDS if k not in entries]
    if missing:
        raise LogFormatError(f"{path}: missing required field(s) {missing}")
    unknown = sorted(set(entries) - set(ARRAY_FIELDS) - {"meta", "format"})
    if unknown:
        raise LogFormatError(f"{path}: unknown entries {unknown}; expected {list(ARRAY_FIELDS)}")
    for name in ARRAY_FIELDS:
        if name in entries and entries[name].dtype != np.float64:
            raise LogFormatError(
                f"{path}: field '{name}' has dtype {entries[name].dtype}, expected float64"
            )
    arrays = {k: entries[k] for k in ARRAY_FIELDS if k in entries}
    return FlightLog(**arrays, meta=meta)


def _string_entry(path: Path, entries: dict[str, np.ndarray], key: str) -> str:
    if key not in entries:
        raise LogFormatError(f"{path}: missing required field '{key}'")
    value = entries[key]
    if value.shape != () or value.dtype.kind != "U":
        raise LogFormatError(f"{path}: entry '{key}' must be a string")
    return str(value[()])


def _parse_meta(path: Path, text: str) -> dict:
    try:
        meta = json.loads(text)
    except json.JSONDecodeError as exc:
        raise LogFormatError(f"{path}: entry 'meta' is not valid JSON ({exc})") from exc
    if not isinstance(meta, dict):
        raise LogFormatError(f"{path}: entry 'meta' must be a JSON object")
    return meta


def _json_default(obj: Any) -> Any:
    """numpy scalars and arrays -> plain Python for json.dumps."""
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f"{type(obj).__name__} is not JSON-serialisable")


def _meta_json(meta: Any) -> str:
    """``meta`` as a JSON string; LogFormatError when it is not a serialisable dict."""
    if not isinstance(meta, dict):
        raise LogFormatError(f"field 'meta': expected a dict, got {type(meta).__name__}")
    try:
        return json.dumps(meta, default=_json_default, sort_keys=True)
    except (TypeError, ValueError) as exc:
        raise LogFormatError(f"field 'meta': not JSON-serialisable ({exc})") from exc
