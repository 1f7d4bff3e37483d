"""A streaming detector's per-value trace: named 1-D columns, one row appended per value.

Both task-boundary detectors (:class:`~curiosity_replay.algos.detector.SNRDetector`, the paper's SNR rule,
and :class:`~curiosity_replay.algos.shift_detector.LogShiftDetector`) record what they saw and computed at
every value (the series of paper Fig. 2; SPEC §5.1 item 4) into a :class:`TraceColumns`. The columns grow by
amortised doubling, so recording stays O(1) per value, and a checkpoint holds the used rows only.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["TraceColumns", "grow_columns"]

#: Rows allocated when a trace starts (and the least a restored trace allocates).
INITIAL_CAPACITY = 1024


def grow_columns(columns: Mapping[str, np.ndarray], used: int, capacity: int) -> dict[str, np.ndarray]:
    """``columns`` reallocated to ``capacity`` rows each, their first ``used`` rows copied."""
    grown = {key: np.empty(capacity, dtype=arr.dtype) for key, arr in columns.items()}
    for key, arr in columns.items():
        grown[key][:used] = arr[:used]
    return grown


def _accepted_kinds(dtype: type[np.generic]) -> str:
    """The numpy dtype kinds a restored column of ``dtype`` may have: integers widen to floats, never back."""
    if dtype is np.bool_:
        return "b"
    return "iuf" if np.dtype(dtype).kind == "f" else "iu"


class TraceColumns:
    """Columns of fixed names and dtypes, ``len(self)`` rows used.

    Args:
        dtypes: column name -> numpy scalar type, in the order :meth:`append` takes a row's values.

    Shape:
        every column: (len(self),)
    """

    __slots__ = ("_dtypes", "_cols", "_arrays", "_len")

    def __init__(self, dtypes: Mapping[str, type[np.generic]]) -> None:
        self._dtypes = dict(dtypes)
        self._len = 0
        self._allocate(INITIAL_CAPACITY)

    def _allocate(self, capacity: int) -> None:
        self._cols = {key: np.empty(capacity, dtype=dt) for key, dt in self._dtypes.items()}
        self._arrays = tuple(self._cols.values())

    @property
    def keys(self) -> tuple[str, ...]:
        """The column names, in row order."""
        return tuple(self._dtypes)

    def __len__(self) -> int:
        return self._len

    def append(self, *row: Any) -> None:
        """Add one row: one value per column, in the order of :attr:`keys`."""
        i = self._len
        if i == self._arrays[0].shape[0]:
            self._cols = grow_columns(self._cols, i, 2 * i)
            self._arrays = tuple(self._cols.values())
        for column, value in zip(self._arrays, row, strict=True):
            column[i] = value
        self._len = i + 1

    def columns(self) -> dict[str, np.ndarray]:
        """Copies of the used rows of every column."""
        return {key: arr[: self._len].copy() for key, arr in self._cols.items()}

    def check(self, src: Any, rows: int) -> dict[str, np.ndarray]:
        """Validate a trace read from a checkpoint (nothing is assigned); return its columns as copies of
        this trace's dtypes.

        Raises:
            ValueError: ``src`` is not a dict of exactly these columns, a column is not of shape
                ``(rows,)``, or its dtype cannot hold this column's values.
        """
        if not isinstance(src, dict) or set(src) != set(self._dtypes):
            raise ValueError(f"state trace must be a dict with keys {self.keys}")
        checked = {}
        for key, dt in self._dtypes.items():
            col = np.asarray(src[key])
            if col.shape != (rows,):
                raise ValueError(f"state trace column {key!r} has shape {col.shape}, expected ({rows},)")
            if col.dtype.kind not in _accepted_kinds(dt):
                raise ValueError(f"state trace column {key!r} has dtype {col.dtype}; expected {np.dtype(dt)}")
            checked[key] = col.astype(dt, copy=True)
        return checked

    def load(self, checked: Mapping[str, np.ndarray]) -> None:
        """Replace every row by the columns of :meth:`check`, with room to grow."""
        rows = len(next(iter(checked.values()))) if checked else 0
        self._allocate(max(INITIAL_CAPACITY, 2 * rows))
        for key, col in checked.items():
            self._cols[key][:rows] = col
        self._len = rows

    def __repr__(self) -> str:
        return f"TraceColumns({len(self)} rows of {', '.join(self.keys)})"
