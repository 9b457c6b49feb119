"""FlightLog (.npz) and the user table formats (.csv, .parquet) of rotorwind.flight.logio."""

from __future__ import annotations

import csv
import inspect
import io
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from rotorwind.errors import LogFormatError
from rotorwind.flight.log import TRUTH_FIELDS, FlightLog
from rotorwind.flight.logio import (
    column_names,
    read_log,
    required_columns,
    schema,
    write_table,
)
from rotorwind.vehicle.dynamics import CONTROL_NAMES, STATE_NAMES

DT = 0.02


def make_log(n: int = 60, truth: bool = True, seed: int = 0) -> FlightLog:
    """A plausible level flight at 30 m/s, 100 m, with small random perturbations."""
    rng = np.random.default_rng(seed)
    t = 1.5 + DT * np.arange(n)
    base = np.array([30.0, 0.0, 1.0, 0.0, -0.35, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, -100.0])
    state = base + 0.05 * rng.standard_normal((n, 12))
    state[:, 9] = 30.0 * t
    accel = np.array([-3.0, 0.0, -9.3]) + 0.05 * rng.standard_normal((n, 3))
    controls = np.array([0.0, 0.025, 0.41, 0.0]) + 0.01 * rng.standard_normal((n, 4))
    if not truth:
        return FlightLog(t, state, accel, controls, meta={"case": "user"})
    return FlightLog(
        t,
        state,
        accel,
        controls,
        state_true=state + 1e-3,
        state_dot_true=0.1 * rng.standard_normal((n, 12)),
        accel_true=accel - 1e-3,
        wind_true=np.column_stack([np.ones(n), 0.5 * np.ones(n), -np.sin(t)]),
        meta={"seed": seed, "case": "case1", "config": {"dt": DT, "names": ["a", "b"]}},
    )


def bits(a: np.ndarray) -> bytes:
    return a.dtype.str.encode() + str(a.shape).encode() + a.tobytes()


# ------------------------------------------------------------------------------------ npz
def test_npz_round_trip_bit_for_bit(tmp_path):
    log = make_log()
    log.state[3, 4] = np.nan  # a dropout survives too
    path = log.save(tmp_path / "flight.npz")
    back = FlightLog.load(path)
    for name, value in log.arrays().items():
        assert bits(getattr(back, name)) == bits(value), name
    assert back.meta == log.meta
    assert all(getattr(back, name) is not None for name in TRUTH_FIELDS)


def test_npz_round_trip_without_truth(tmp_path):
    log = make_log(truth=False)
    back = FlightLog.load(log.save(tmp_path / "real.npz"))
    assert all(getattr(back, name) is None for name in TRUTH_FIELDS)
    assert back.state_true is None and back.wind_true is None
    assert bits(back.state) == bits(log.state)


def test_save_is_atomic_and_leaves_no_temp_file(tmp_path):
    make_log().save(tmp_path / "a.npz")
    assert os.listdir(tmp_path) == ["a.npz"]


def test_interrupted_save_leaves_existing_file_untouched(tmp_path, monkeypatch):
    path = tmp_path / "a.npz"
    make_log(seed=1).save(path)
    before = path.read_bytes()

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(OSError, match="disk full"):
        make_log(seed=2).save(path)
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["a.npz"]


def test_save_refuses_table_suffix(tmp_path):
    with pytest.raises(LogFormatError, match="write_table"):
        make_log().save(tmp_path / "a.csv")


def test_load_missing_required_field(tmp_path):
    log = make_log(truth=False)
    path = tmp_path / "bad.npz"
    np.savez(path, t=log.t, state=log.state, controls=log.controls, meta=np.array("{}"),
             format=np.array("rotorwind.flightlog/1"))  # fmt: skip
    with pytest.raises(LogFormatError, match=r"missing required field\(s\) \['accel'\]"):
        FlightLog.load(path)


def test_load_rejects_unknown_entries_garbage_and_pickles(tmp_path):
    log = make_log(truth=False)
    arrays = log.arrays()
    extra = tmp_path / "extra.npz"
    np.savez(extra, **arrays, wind=log.accel, meta=np.array("{}"),
             format=np.array("rotorwind.flightlog/1"))  # fmt: skip
    with pytest.raises(LogFormatError, match=r"unknown entries \['wind'\]"):
        FlightLog.load(extra)
    garbage = tmp_path / "garbage.npz"
    garbage.write_bytes(b"PK\x03\x04 this is not a zip")
    with pytest.raises(LogFormatError, match="npz"):
        FlightLog.load(garbage)
    pickled = tmp_path / "pickled.npz"
    np.savez(pickled, **arrays, meta=np.array([{"a": 1}], dtype=object),
             format=np.array("rotorwind.flightlog/1"))  # fmt: skip
    with pytest.raises(LogFormatError):
        FlightLog.load(pickled)
    no_format = tmp_path / "no_format.npz"
    np.savez(no_format, **arrays, meta=np.array("{}"))
    with pytest.raises(LogFormatError, match="'format'"):
        FlightLog.load(no_format)


def test_validate_shapes_time_and_finiteness():
    log = make_log()
    log.accel = log.accel[:-1]
    with pytest.raises(LogFormatError, match=r"field 'accel': expected shape \(60, 3\)"):
        log.validate()
    log = make_log()
    log.t[5] = log.t[4]
    with pytest.raises(LogFormatError, match="field 't': not strictly increasing at row 5"):
        log.validate()
    log = make_log()
    log.t[7] = np.nan
    with pytest.raises(LogFormatError, match="field 't': non-finite time nan at row 7"):
        log.validate(allow_nan=True)
    log = make_log()
    log.state[3, 4] = np.nan
    with pytest.raises(LogFormatError, match=r"'state': .* row 3, column 4 \(theta\)"):
        log.validate()
    log.validate(allow_nan=True)
    log.controls[2, 1] = np.inf
    with pytest.raises(LogFormatError, match=r"'controls': .* row 2, column 1 \(dB\)"):
        log.validate(allow_nan=True)
    log = make_log()
    log.meta["bad"] = object()
    with pytest.raises(LogFormatError, match="meta"):
        log.validate()


def test_slice_dt_n():
    log = make_log(n=100)
    assert log.n == 100
    assert log.dt == pytest.approx(DT)
    part = log.slice(log.t[10], log.t[19])
    assert part.n == 10 and all(getattr(part, name) is not None for name in TRUTH_FIELDS)
    assert np.array_equal(part.state, log.state[10:20])
    assert part.meta["slice_s"] == [log.t[10], log.t[19]]
    with pytest.raises(LogFormatError, match="t0 <= t1"):
        log.slice(2.0, 1.0)


# ------------------------------------------------------------------------------------ schema
def test_schema_matches_state_and_control_order():
    cols = schema()["columns"]
    for c in cols:
        assert {"name", "unit", "frame", "description", "required_by"} <= set(c)
    state = [c["name"].split("_")[0] for c in cols if c["field"] == "state"]
    assert tuple(state) == STATE_NAMES
    controls = [c["name"].split("_")[0] for c in cols if c["field"] == "controls"]
    assert tuple(controls) == CONTROL_NAMES
    assert required_columns(["ekf"]) == ["time_s"] + column_names("state") + column_names(
        "controls"
    )
    assert set(required_columns(["vt"])) - set(required_columns(["ekf"])) == set(
        column_names("accel")
    )
    assert all(c["required_by"] == [] for c in cols if c["field"] == "wind_true")
    default = inspect.signature(read_log).parameters["min_rate_hz"].default
    assert default == schema()["min_rate_hz_default"]


# ------------------------------------------------------------------------------------ tables
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_round_trip(tmp_path, suffix):
    log = make_log()
    log.accel[4, 2] = np.nan
    log.state[0, 0] = 1e-17
    path = write_table(log, tmp_path / f"flight{suffix}")
    back = read_log(path)
    for name in ("t", "state", "accel", "controls", "wind_true"):
        np.testing.assert_allclose(getattr(back, name), getattr(log, name), rtol=0, atol=1e-12)
        assert np.array_equal(getattr(back, name), getattr(log, name), equal_nan=True), name
    assert back.state_true is None and back.accel_true is None
    assert back.meta["format"] == suffix[1:] and back.meta["source"] == str(path)
    assert os.listdir(tmp_path) == [path.name]


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_table_without_wind(tmp_path, suffix):
    back = read_log(write_table(make_log(truth=False), tmp_path / f"f{suffix}"))
    assert back.wind_true is None


def test_write_table_unknown_suffix(tmp_path):
    with pytest.raises(LogFormatError, match="supported: .npz, .csv, .parquet"):
        write_table(make_log(), tmp_path / "a.xlsx")


def table(log: FlightLog | None = None) -> dict[str, list]:
    """Column name -> list of values of a valid log's table."""
    log = log or make_log()
    buf = tmp_csv_text(log)
    rows = list(csv.reader(io.StringIO(buf)))
    return {name: [float(r[j]) for r in rows[1:]] for j, name in enumerate(rows[0])}


def tmp_csv_text(log: FlightLog) -> str:
    with tempfile.TemporaryDirectory() as d:
        return write_table(log, Path(d) / "x.csv").read_text()


def write_csv(path: Path, cols: dict[str, list], header: list[str] | None = None) -> Path:
    header = header or list(cols)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for row in zip(*(cols[h] for h in header), strict=True):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    return path


def test_missing_required_column(tmp_path):
    cols = table()
    del cols["ax_mps2"], cols["q_radps"]
    path = write_csv(tmp_path / "a.csv", cols)
    with pytest.raises(LogFormatError, match=r"missing required column\(s\) \['q_radps', 'ax"):
        read_log(path)


def test_accelerometer_optional_for_ekf_only(tmp_path):
    cols = table()
    for name in ("ax_mps2", "ay_mps2", "az_mps2"):
        del cols[name]
    cols["flight_mode"] = ["auto"] * len(cols["time_s"])
    back = read_log(write_csv(tmp_path / "a.csv", cols), estimators=["ekf"])
    assert np.isnan(back.accel).all()
    assert back.meta["missing_columns"] == ["ax_mps2", "ay_mps2", "az_mps2"]
    assert back.meta["ignored_columns"] == ["flight_mode"]


def test_duplicated_column(tmp_path):
    cols = table()
    header = list(cols) + ["p_radps"]
    path = write_csv(tmp_path / "a.csv", cols, header)
    with pytest.raises(LogFormatError, match=r"duplicated column\(s\) \['p_radps'\]"):
        read_log(path)


def test_non_numeric_cell(tmp_path):
    cols = table()
    cols["q_radps"][2] = "abc"
    path = write_csv(tmp_path / "a.csv", cols)
    with pytest.raises(LogFormatError, match=r"row 2 \(line 4\), column 'q_radps': non-numeric"):
        read_log(path)


def test_time_not_increasing_and_nan_time(tmp_path):
    cols = table()
    cols["time_s"][3] = cols["time_s"][2]
    with pytest.raises(LogFormatError, match="row 3, column 'time_s': time not strictly incr"):
        read_log(write_csv(tmp_path / "a.csv", cols))
    cols = table()
    cols["time_s"][4] = math.nan
    with pytest.raises(LogFormatError, match="row 4, column 'time_s': time must be finite"):
        read_log(write_csv(tmp_path / "b.csv", cols))
    cols["time_s"][4] = ""
    with pytest.raises(LogFormatError, match="row 4, column 'time_s'"):
        read_log(write_csv(tmp_path / "c.csv", cols))


@pytest.mark.parametrize(
    ("name", "value", "pattern"),
    [
        ("theta_rad", -20.0, "column 'theta_rad'.*looks like degrees"),
        ("phi_rad", 5.0, "column 'phi_rad'.*looks like degrees"),
        ("psi_rad", 270.0, "column 'psi_rad'.*looks like degrees"),
        ("dC_rad", 23.0, "column 'dC_rad'.*looks like degrees"),
        ("u_mps", 108.0, "column 'u_mps'.*flight envelope.*km/h"),
        ("w_mps", -150.0, "column 'w_mps'.*flight envelope"),
        ("r_radps", 45.0, "column 'r_radps'.*deg/s"),
        ("x_m", math.inf, "column 'x_m': infinite value"),
    ],
)
def test_implausible_values(tmp_path, name, value, pattern):
    cols = table()
    cols[name][6] = value
    with pytest.raises(LogFormatError, match="row 6, " + pattern):
        read_log(write_csv(tmp_path / "a.csv", cols))


def test_sample_rate_too_low(tmp_path):
    cols = table()
    cols["time_s"] = [0.1 * k for k in range(len(cols["time_s"]))]
    path = write_csv(tmp_path / "a.csv", cols)
    with pytest.raises(LogFormatError, match="sample rate 10 Hz .* below the minimum 20 Hz"):
        read_log(path)
    assert read_log(path, min_rate_hz=5.0).n == len(cols["time_s"])


def test_unknown_suffix(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("time_s\n")
    with pytest.raises(LogFormatError, match=r"unsupported file type '\.txt'; supported: \.npz"):
        read_log(path)


def test_truncated_row_and_empty_file(tmp_path):
    text = tmp_csv_text(make_log())
    path = tmp_path / "a.csv"
    lines = text.splitlines()
    path.write_text("\n".join(lines[:11] + [",".join(lines[11].split(",")[:3])]))
    with pytest.raises(LogFormatError, match=r"row 10 \(line 12\): 3 cells, expected 23 .*trunc"):
        read_log(path)
    path.write_text("")
    with pytest.raises(LogFormatError, match="empty file"):
        read_log(path)


def test_partial_wind_columns(tmp_path):
    cols = table()
    del cols["vg_mps"]
    with pytest.raises(LogFormatError, match=r"wind columns come together: missing \['vg_mps'\]"):
        read_log(write_csv(tmp_path / "a.csv", cols))


def test_nan_and_empty_measurement_cells_pass(tmp_path):
    cols = table()
    cols["u_mps"][3] = math.nan
    cols["az_mps2"][5] = ""
    back = read_log(write_csv(tmp_path / "a.csv", cols))
    assert np.isnan(back.state[3, 0]) and np.isnan(back.accel[5, 2])
    assert np.isfinite(np.delete(back.state, 3, axis=0)).all()


def test_parquet_bad_types_and_corrupt_file(tmp_path):
    cols = table()
    texts = {k: pa.array(v) for k, v in cols.items()}
    texts["p_radps"] = pa.array([str(v) for v in cols["p_radps"]][:-1] + ["oops"])
    pq.write_table(pa.table(texts), tmp_path / "s.parquet")
    last = len(cols["p_radps"]) - 1
    with pytest.raises(LogFormatError, match=f"row {last}, column 'p_radps': non-numeric"):
        read_log(tmp_path / "s.parquet")
    flags = dict(texts, p_radps=pa.array([True] * len(cols["p_radps"])))
    pq.write_table(pa.table(flags), tmp_path / "b.parquet")
    with pytest.raises(LogFormatError, match="column 'p_radps': Arrow type bool"):
        read_log(tmp_path / "b.parquet")
    (tmp_path / "c.parquet").write_bytes(b"PAR1 not really")
    with pytest.raises(LogFormatError, match="not a readable Parquet file"):
        read_log(tmp_path / "c.parquet")


# ------------------------------------------------------------------------------------ property
def _garbage_csv(data, cols: dict[str, list]) -> bytes:
    """A valid table's CSV text, damaged by a random set of mutations."""
    names = list(cols)
    n = len(cols["time_s"])
    rows = [[cols[c][k] for c in names] for k in range(n)]
    if data.draw(st.booleans()):
        rows = data.draw(st.permutations(rows))
    for _ in range(data.draw(st.integers(0, 3))):
        j = data.draw(st.integers(0, len(names) - 1))
        start = data.draw(st.integers(0, n - 1))
        value = data.draw(
            st.sampled_from([math.nan, math.inf, -1e300, 1e300, "", "x", "1e999", "--"])
        )
        for k in range(start, min(n, start + data.draw(st.integers(1, 10)))):
            rows[k][j] = value
    header = list(names)
    if data.draw(st.booleans()):
        header[data.draw(st.integers(0, len(header) - 1))] = data.draw(
            st.sampled_from(["", "time_s", "ax_mps2", "junk"])
        )
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for row in rows:
        w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    raw = buf.getvalue().encode()
    cut = data.draw(st.integers(0, len(raw)))
    raw = raw[:cut] if data.draw(st.booleans()) else raw
    if data.draw(st.booleans()):
        raw += data.draw(st.binary(max_size=20))
    return raw


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None
)
@given(data=st.data())
def test_garbage_tables_give_log_or_log_format_error(data):
    cols = table(make_log(n=25, seed=data.draw(st.integers(0, 3))))
    with tempfile.TemporaryDirectory() as d:
        if data.draw(st.booleans()):
            path = Path(d) / "g.csv"
            path.write_bytes(_garbage_csv(data, cols))
        else:
            path = Path(d) / "g.parquet"
            arrays = {}
            for name, values in cols.items():
                values = list(values)
                k = data.draw(st.integers(0, len(values) - 1))
                values[k] = data.draw(
                    st.sampled_from([values[k], math.nan, 1e300, -math.inf, None])
                )
                arrays[name] = pa.array(values, pa.float64())
            if data.draw(st.booleans()):
                arrays["time_s"] = pa.array(data.draw(st.permutations(cols["time_s"])))
            if data.draw(st.booleans()):
                arrays["u_mps"] = pa.array([str(v) for v in cols["u_mps"][:-1]] + ["?"])
            pq.write_table(pa.table(arrays), path)
            if data.draw(st.booleans()):
                raw = path.read_bytes()
                path.write_bytes(raw[: data.draw(st.integers(0, len(raw)))])
        try:
            log = read_log(path)
        except LogFormatError:
            event("LogFormatError")
            return
        event("FlightLog")
        assert isinstance(log, FlightLog)
        log.validate(allow_nan=True)
