"""The per-value trace both task-boundary detectors record (curiosity_replay.algos.trace_columns)."""

from __future__ import annotations

import numpy as np
import pytest

from curiosity_replay.algos.trace_columns import INITIAL_CAPACITY, TraceColumns

DTYPES = {"index": np.int64, "value": np.float64, "boundary": np.bool_}


def filled(rows: int) -> TraceColumns:
    trace = TraceColumns(DTYPES)
    for i in range(rows):
        trace.append(i, i / 2, i % 7 == 0)
    return trace


def test_rows_survive_every_doubling_in_order():
    rows = 4 * INITIAL_CAPACITY + 3
    cols = filled(rows).columns()
    assert len(filled(rows)) == rows
    np.testing.assert_array_equal(cols["index"], np.arange(rows))
    np.testing.assert_array_equal(cols["value"], np.arange(rows) / 2)
    np.testing.assert_array_equal(cols["boundary"], np.arange(rows) % 7 == 0)
    assert {k: c.dtype for k, c in cols.items()} == {k: np.dtype(d) for k, d in DTYPES.items()}


def test_columns_are_copies():
    trace = filled(5)
    trace.columns()["value"][:] = -1.0
    assert trace.columns()["value"][0] == 0.0


def test_a_checked_and_loaded_trace_goes_on_as_the_original():
    original, restored = filled(1500), TraceColumns(DTYPES)
    restored.load(restored.check(original.columns(), 1500))
    for trace in (original, restored):
        trace.append(1500, 750.0, False)
    for key, col in original.columns().items():
        np.testing.assert_array_equal(restored.columns()[key], col)


def test_an_integer_column_widens_to_float_on_load():
    trace = TraceColumns(DTYPES)
    state = filled(3).columns() | {"value": np.arange(3)}
    assert trace.check(state, 3)["value"].dtype == np.float64


@pytest.mark.parametrize("change, message", [
    (lambda s: {k: v for k, v in s.items() if k != "boundary"}, "must be a dict with keys"),
    (lambda s: s | {"value": s["value"][:2]}, r"'value' has shape \(2,\), expected \(3,\)"),
    (lambda s: s | {"index": s["value"]}, "'index' has dtype float64; expected int64"),
    (lambda s: s | {"boundary": s["index"]}, "'boundary' has dtype int64; expected bool"),
])
def test_a_bad_trace_is_refused_naming_the_column(change, message):
    trace = filled(2)
    with pytest.raises(ValueError, match=message):
        trace.check(change(filled(3).columns()), 3)
    assert len(trace) == 2
