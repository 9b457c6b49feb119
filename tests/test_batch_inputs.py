"""stack_logs on a batch whose logs share t and meta (the batched VT's noisy copies): the
shared objects are checked once, every log's own arrays still each time; arrays all the logs
share are one expanded view; the validity mask is exact."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rotorwind.errors import LogFormatError
from rotorwind.estimation.base import _finite_rows, stack_logs
from tests.test_log import make_log


def copies(n: int = 4):
    """n logs sharing the first one's t and meta, each with its own accel array."""
    log = make_log(40)
    return [dataclasses.replace(log, accel=log.accel + 0.01 * i) for i in range(n)]


def test_shared_batch_equals_unshared_batch():
    shared = copies()
    own = [dataclasses.replace(lg, t=lg.t.copy(), meta=dict(lg.meta)) for lg in shared]
    a, b = stack_logs(shared, "state", "accel"), stack_logs(own, "state", "accel")
    np.testing.assert_array_equal(a.meas.numpy(), b.meas.numpy())
    np.testing.assert_array_equal(a.state.numpy(), b.state.numpy())
    assert a.dt == b.dt


def test_shared_batch_still_checks_each_logs_arrays():
    logs = copies()
    bad = logs[2].accel.copy()
    bad[5, 1] = np.inf
    logs[2] = dataclasses.replace(logs[2], accel=bad)
    with pytest.raises(LogFormatError, match="field 'accel': non-finite value inf at row 5"):
        stack_logs(logs, "state", "accel")


def test_shared_meta_checked_once_but_checked():
    logs = copies()
    logs[0].meta["bad"] = object()  # the shared dict: every log carries it
    with pytest.raises(LogFormatError, match="field 'meta'"):
        stack_logs(logs, "state", "accel")


def test_a_log_with_its_own_time_axis_is_compared():
    logs = copies()
    logs[3] = dataclasses.replace(logs[3], t=logs[3].t + 1e-3)
    with pytest.raises(LogFormatError, match="log 3 differs"):
        stack_logs(logs, "state", "accel")


def test_arrays_every_log_shares_stack_as_one_read_only_view():
    shared = copies()  # one state array, each log its own accel
    b = stack_logs(shared, "state", "accel")
    assert b.state.stride(0) == 0 and b.meas.stride(0) != 0
    np.testing.assert_array_equal(b.state.numpy(), np.stack([lg.state for lg in shared]))
    with pytest.raises(RuntimeError):  # in-place writes refused: the logs' arrays are safe
        b.state.add_(1.0)
    one = stack_logs(shared[:1], "state", "accel")  # a single log is copied
    assert not np.shares_memory(one.state.numpy(), shared[0].state)


def test_valid_rows_exact_where_a_row_sum_overflows():
    a = np.zeros((2, 5, 3))
    a[0, 1] = (1e308, 1e308, -1e308)  # finite entries, overflowing sum
    a[0, 2, 1], a[1, 3, 0], a[1, 4, 2] = np.nan, np.inf, -np.inf
    expected = np.isfinite(a).all(-1)
    np.testing.assert_array_equal(_finite_rows(a), expected)
    assert expected[0, 1] and not expected[0, 2]
