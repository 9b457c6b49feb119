"""Users' own flight logs: the documented table schema, CSV/Parquet reading and writing.

The columns, their units, frames, which estimator needs each and their plausibility limits live in
``log_schema.json`` next to this module (see `schema`).  `read_log` turns a .npz, .csv or .parquet
file into a validated `FlightLog`; any defect of the file is a LogFormatError that names the
column and row and says what was expected.  `write_table` writes the schema's columns with full
float precision, so a table written and read back gives the same float64 values.
"""

from __future__ import annotations

import copy
import csv
import functools
import io
import json
import math
import os
from collections.abc import Iterable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import atomic_write
from ..errors import LogFormatError
from .log import FlightLog, _meta_json

SUPPORTED_SUFFIXES = (".npz", ".csv", ".parquet")
ESTIMATORS = ("vt", "ekf")
TIME = "time_s"
_META_KEY = b"rotorwind.meta"


# ------------------------------------------------------------------------------------ schema
@functools.cache
def _schema() -> dict:
    text = resources.files(__package__).joinpath("log_schema.json").read_text(encoding="utf-8")
    return json.loads(text)


def schema() -> dict:
    """The parsed ``log_schema.json`` (a fresh copy: callers may modify it)."""
    return copy.deepcopy(_schema())


def _columns() -> list[dict]:
    return _schema()["columns"]


@functools.cache
def _known() -> frozenset[str]:
    return frozenset(c["name"] for c in _columns())


def column_names(field: str | None = None) -> list[str]:
    """Schema column names, in schema order; only those filling ``field`` when given."""
    return [c["name"] for c in _columns() if field is None or c["field"] == field]


def required_columns(estimators: Iterable[str] = ESTIMATORS) -> list[str]:
    """Columns that at least one of ``estimators`` ('vt', 'ekf') needs."""
    estimators = tuple(estimators)
    unknown = sorted(set(estimators) - set(ESTIMATORS))
    if unknown:
        raise ValueError(f"unknown estimator(s) {unknown}; expected a subset of {ESTIMATORS}")
    return [c["name"] for c in _columns() if set(c["required_by"]) & set(estimators)]


# ------------------------------------------------------------------------------------ reading
def read_log(
    path: str | os.PathLike,
    *,
    min_rate_hz: float = 20.0,
    estimators: Sequence[str] = ESTIMATORS,
) -> FlightLog:
    """Read a flight log from .npz, .csv or .parquet (chosen by suffix) and validate it.

    Table files: the columns of `schema`; those needed by ``estimators`` must be present (a
    missing optional one, e.g. the accelerometer for an EKF-only run, is filled with NaN and
    listed in ``meta['missing_columns']``).  Empty/NaN cells pass through as NaN (dropouts),
    except in time_s.  The sample rate 1/median(dt) must be >= ``min_rate_hz`` [Hz].
    Truth fields are None except ``wind_true`` when ug_mps, vg_mps, wg_mps are all present.

    Raises LogFormatError (a ValueError) on any defect of the file, and when the path does
    not exist, is a directory or cannot be read.
    """
    path = Path(path)
    _check_readable(path)
    suffix = path.suffix.lower()
    required = required_columns(estimators)
    if suffix == ".npz":
        return FlightLog.load(path)
    if suffix == ".csv":
        header, columns, extra = _read_csv(path, required)
    elif suffix == ".parquet":
        header, columns, extra = _read_parquet(path, required)
    else:
        raise LogFormatError(
            f"{path}: unsupported file type '{path.suffix}'; supported: "
            + ", ".join(SUPPORTED_SUFFIXES)
        )
    _check_columns(columns, min_rate_hz)
    log = _build_log(path, suffix[1:], header, columns)
    log.meta.update(extra)
    return log


def _check_readable(path: Path) -> None:
    """A missing, directory or unreadable path -> one LogFormatError line, not an OSError."""
    if not path.exists():
        raise LogFormatError(f"{path}: no such file (the flight log to read)")
    if path.is_dir():
        raise LogFormatError(f"{path}: is a directory, expected a flight log file")
    try:
        with path.open("rb"):
            pass
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot be read ({exc.strerror or exc})") from exc


def _check_header(header: list[str], required: list[str]) -> None:
    """Duplicated schema columns or missing required ones -> LogFormatError."""
    known = _known()
    seen, dups = set(), []
    for name in header:
        if name in seen and name in known and name not in dups:
            dups.append(name)
        seen.add(name)
    if dups:
        raise LogFormatError(f"duplicated column(s) {dups}; each column may appear once")
    missing = [name for name in required if name not in seen]
    if missing:
        raise LogFormatError(
            f"missing required column(s) {missing}; found {header}. "
            "See rotorwind.flight.logio.schema() for the expected names and units"
        )


def _parse_cell(text: Any, row: int, name: str, where: str = "") -> float:
    """One table cell -> float; empty -> NaN; anything else -> LogFormatError."""
    if text is None:
        return math.nan
    if isinstance(text, bool):
        raise LogFormatError(f"row {row}{where}, column '{name}': boolean cell, expected a number")
    if isinstance(text, int | float):
        return float(text)
    cell = str(text).strip()
    if cell == "":
        return math.nan
    try:
        return float(cell)
    except ValueError:
        shown = cell if len(cell) <= 40 else cell[:37] + "..."
        raise LogFormatError(
            f"row {row}{where}, column '{name}': non-numeric cell {shown!r}, expected a number"
        ) from None


def _read_csv(path: Path, required: list[str]) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Header, the schema columns (float64, shape (N,)) and extra meta of a CSV file."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as exc:
        raise LogFormatError(f"{path}: not UTF-8 text ({exc})") from exc
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot be read ({exc.strerror or exc})") from exc
    try:
        rows = [(i, row) for i, row in enumerate(_csv_rows(text), start=1) if row]
    except csv.Error as exc:
        raise LogFormatError(f"{path}: malformed CSV ({exc})") from exc
    if not rows:
        raise LogFormatError(f"{path}: empty file, expected a header row of column names")
    header = [name.strip() for name in rows[0][1]]
    _check_header(header, required)
    wanted = {name: j for j, name in enumerate(header) if name in _known()}
    values = {name: np.empty(len(rows) - 1) for name in wanted}
    for k, (line, row) in enumerate(rows[1:]):
        if len(row) != len(header):
            raise LogFormatError(
                f"row {k} (line {line}): {len(row)} cells, expected {len(header)} "
                "as in the header (truncated or malformed file?)"
            )
        for name, j in wanted.items():
            values[name][k] = _parse_cell(row[j], k, name, f" (line {line})")
    return header, values, {}


def _csv_rows(text: str) -> list[list[str]]:
    return list(csv.reader(io.StringIO(text, newline="")))


def _read_parquet(path: Path, required: list[str]) -> tuple[list[str], dict[str, np.ndarray], dict]:
    """Header, the schema columns (float64, shape (N,)) and extra meta of a Parquet file.

    The extra meta is ``{'stored_meta': ...}`` when the file carries `write_table`'s metadata.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pq.read_table(path)
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise LogFormatError(f"{path}: not a readable Parquet file ({exc})") from exc
    header = [str(name) for name in table.column_names]
    _check_header(header, required)
    values = {
        name: _parquet_column(table.column(name), name) for name in header if name in _known()
    }
    return header, values, _stored_meta(table.schema.metadata or {})


def _stored_meta(metadata: dict) -> dict:
    """``{'stored_meta': meta}`` from Parquet key-value metadata written by `write_table`."""
    text = metadata.get(_META_KEY)
    if text is None:
        return {}
    try:
        return {"stored_meta": json.loads(text)}
    except (UnicodeDecodeError, json.JSONDecodeError):
        return {}


def _parquet_column(column, name: str) -> np.ndarray:
    """One Arrow column -> float64 (N,): numbers directly (nulls -> NaN), text cell by cell."""
    import pyarrow as pa

    kind = column.type
    if pa.types.is_floating(kind) or pa.types.is_integer(kind):
        return np.asarray(
            column.cast(pa.float64(), safe=False).to_numpy(zero_copy_only=False), np.float64
        )
    if pa.types.is_string(kind) or pa.types.is_large_string(kind) or pa.types.is_null(kind):
        cells = column.to_pylist()
        return np.array([_parse_cell(c, k, name) for k, c in enumerate(cells)], np.float64)
    raise LogFormatError(f"column '{name}': Arrow type {kind}, expected a number (float64)")


# ------------------------------------------------------------------------------------ checks
def _check_columns(columns: dict[str, np.ndarray], min_rate_hz: float) -> None:
    """Time axis, sample rate, infinities and plausibility limits of the parsed columns."""
    _check_time(columns[TIME], min_rate_hz)
    limits = {c["name"]: c for c in _columns() if "max_abs" in c}
    for name, values in columns.items():
        if name == TIME:
            continue
        inf = np.isinf(values)
        if inf.any():
            row = int(np.argmax(inf))
            raise LogFormatError(
                f"row {row}, column '{name}': infinite value, expected a finite number "
                "(leave the cell empty or NaN for a dropout)"
            )
        if name in limits:
            _check_limit(name, values, limits[name])


def _check_time(t: np.ndarray, min_rate_hz: float) -> None:
    if t.size < 2:
        raise LogFormatError(f"column '{TIME}': {t.size} row(s), a flight log needs at least 2")
    bad = ~np.isfinite(t)
    if bad.any():
        row = int(np.argmax(bad))
        raise LogFormatError(f"row {row}, column '{TIME}': time must be finite, got {t[row]}")
    step = np.diff(t)
    if (step <= 0).any():
        row = int(np.argmax(step <= 0)) + 1
        raise LogFormatError(
            f"row {row}, column '{TIME}': time not strictly increasing "
            f"({t[row]!r} after {t[row - 1]!r}); sort the rows and drop duplicates"
        )
    rate = 1.0 / float(np.median(step))
    if rate < min_rate_hz:
        raise LogFormatError(
            f"column '{TIME}': sample rate {rate:.6g} Hz (median step {1 / rate:.6g} s) is "
            f"below the minimum {min_rate_hz:g} Hz (is time in seconds?)"
        )


def _check_limit(name: str, values: np.ndarray, column: dict) -> None:
    with np.errstate(invalid="ignore"):
        over = np.abs(values) > column["max_abs"]
    if over.any():
        row = int(np.argmax(over))
        raise LogFormatError(
            f"row {row}, column '{name}': |value| = {abs(values[row]):.6g} {column['unit']} "
            f"exceeds {column['max_abs']:.6g}: {column['if_exceeded']}"
        )


# ------------------------------------------------------------------------------------ build
def _stack(columns: dict[str, np.ndarray], field: str, n: int) -> tuple[np.ndarray, list[str]]:
    """The (N, k) array of one FlightLog field; absent columns filled with NaN (and listed)."""
    names = column_names(field)
    absent = [name for name in names if name not in columns]
    nan = np.full(n, np.nan)
    return np.column_stack([columns.get(name, nan) for name in names]), absent


def _build_log(
    path: Path, fmt: str, header: list[str], columns: dict[str, np.ndarray]
) -> FlightLog:
    """FlightLog from checked columns; meta records the source, format and column bookkeeping."""
    t = columns[TIME]
    n = t.size
    state, miss_s = _stack(columns, "state", n)
    accel, miss_a = _stack(columns, "accel", n)
    controls, miss_c = _stack(columns, "controls", n)
    wind, miss_w = _stack(columns, "wind_true", n)
    if miss_w and len(miss_w) < 3:
        raise LogFormatError(f"wind columns come together: missing {miss_w}, or drop all three")
    meta = {
        "source": str(path),
        "format": fmt,
        "schema_version": _schema()["version"],
        "ignored_columns": [name for name in header if name not in columns],
        "missing_columns": miss_s + miss_a + miss_c,
    }
    log = FlightLog(t, state, accel, controls, wind_true=None if miss_w else wind, meta=meta)
    return log.validate(allow_nan=True)


# ------------------------------------------------------------------------------------ writing
def _table_columns(log: FlightLog) -> dict[str, np.ndarray]:
    """Schema column name -> (N,) float64 values of ``log`` (wind only when present)."""
    out = {TIME: log.t}
    for c in _columns():
        if c["field"] == "t" or (c["field"] == "wind_true" and log.wind_true is None):
            continue
        out[c["name"]] = getattr(log, c["field"])[:, c["index"]]
    return out


def write_table(log: FlightLog, path: str | os.PathLike) -> Path:
    """Write ``log`` as .csv (repr precision, exact round trip), .parquet (float64) or .npz.

    Tables hold the schema's columns only: time, measured state, controls, accelerometer and,
    when present, the true wind; the other truth fields need .npz.  The write is atomic.
    Parquet also stores ``log.meta`` as JSON in the file's key-value metadata.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise LogFormatError(
            f"{path}: unsupported file type '{path.suffix}'; supported: "
            + ", ".join(SUPPORTED_SUFFIXES)
        )
    log.validate(allow_nan=True)
    if suffix == ".npz":
        return log.save(path)
    columns = _table_columns(log)
    if suffix == ".csv":
        atomic_write(path, lambda fh: fh.write(_csv_text(columns).encode("utf-8")))
    else:
        atomic_write(path, lambda fh: _write_parquet(fh, columns, log.meta))
    return path


def _csv_text(columns: dict[str, np.ndarray]) -> str:
    buf = io.StringIO(newline="")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for row in zip(*(v.tolist() for v in columns.values()), strict=True):
        writer.writerow([repr(x) for x in row])
    return buf.getvalue()


def _write_parquet(fh, columns: dict[str, np.ndarray], meta: dict) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({k: pa.array(v, pa.float64()) for k, v in columns.items()})
    table = table.replace_schema_metadata({_META_KEY: _meta_json(meta)})
    pq.write_table(table, fh)
