"""What both streaming task-boundary detectors share: a value counter, the boundaries, an optional trace.

:class:`StreamDetector` is the base of :class:`~curiosity_replay.algos.detector.SNRDetector` (the SNR rule of
Pathmanathan, Díaz-Rodríguez, Del Ser 2023, paper Eq. 1-4; SPEC §3.7) and of
:class:`~curiosity_replay.algos.shift_detector.LogShiftDetector` (the scale-free log-shift rule). It holds the
state they keep alike (values received, 0-based boundary indices, the per-value trace of paper Fig. 2 /
SPEC §5.1 item 4 in a :class:`~curiosity_replay.algos.trace_columns.TraceColumns`), the properties that
read it, and the checks of those entries of a ``state_dict``. Each subclass writes its own ``update`` (the
hot path, which reads ``_t``, ``_boundaries`` and ``_tr`` directly), ``state_dict``, ``check_state`` and
``load_state_dict``; this class adds nothing to ``update``. :func:`as_value` is the conversion both ``update``
methods apply to a value that is not a Python float.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.trace_columns import TraceColumns

__all__ = ["StreamDetector", "as_value"]

#: dtype kinds of numpy scalars and 0-d arrays that ``float()`` converts but that hold no real number.
_NOT_REAL_KINDS = frozenset("bUS")


def as_value(value: Any) -> float:
    """``value`` (a real number, Python or numpy) as a float for a detector's ``update``.

    Raises:
        ValueError: ``value`` is a string or a bool (Python or numpy), which ``float()`` would take as the
            stream values 0.3 or 1.0 (a bad type is a ``ValueError``, as everywhere in the library:
            :mod:`curiosity_replay.validation`). Anything else ``float()`` cannot convert raises its own
            ``TypeError``.
    """
    kind = getattr(getattr(value, "dtype", None), "kind", "")
    if isinstance(value, (str, bytes, bool)) or kind in _NOT_REAL_KINDS:
        raise ValueError(f"value must be a real number (a Python or numpy float or int, e.g. a curiosity); got "
                        f"{value!r} ({type(value).__name__}); pass the number itself, not its text or a flag")
    return float(value)


class StreamDetector:
    """Base of the streaming task-boundary detectors: counter, boundaries, optional trace, their checks.

    Args:
        trace_dtypes: trace column name -> numpy scalar type, in the order ``update`` appends a row.
        record_trace: record one trace row per value (see :meth:`trace`).

    Shape:
        trace(): dict of 1-D arrays of length ``n_seen`` (the subclass's ``TRACE_KEYS``).
    """

    __slots__ = ("_boundaries", "_t", "_tr")

    _t: int
    _boundaries: list[int]
    _tr: TraceColumns | None

    def __init__(self, trace_dtypes: Mapping[str, type[np.generic]], record_trace: bool) -> None:
        self._t = 0  # values received
        self._boundaries = []
        self._tr = TraceColumns(trace_dtypes) if record_trace else None

    @property
    def record_trace(self) -> bool:
        """Whether a per-value trace is recorded."""
        return self._tr is not None

    @property
    def n_seen(self) -> int:
        """Number of values received so far."""
        return self._t

    @property
    def boundaries(self) -> list[int]:
        """0-based indices of the values at which a boundary fired (a copy)."""
        return list(self._boundaries)

    def trace(self) -> dict[str, np.ndarray]:
        """The recorded per-value trace (the series of paper Fig. 2; SPEC §5.1 item 4).

        Returns:
            Copies of the columns of the subclass module's ``TRACE_KEYS`` (their dtypes and meaning are
            listed there), one row per value received.

        Raises:
            RuntimeError: if the detector was built with ``record_trace=False``.

        Shape:
            every column: (n_seen,)
        """
        if self._tr is None:
            raise RuntimeError(f"trace() needs {type(self).__name__}(..., record_trace=True)")
        return self._tr.columns()

    # ------------------------------------------------------------------ checks of a state_dict

    def _check_state_keys(self, state: Any, keys: tuple[str, ...]) -> None:
        """Refuse ``state`` unless it is a dict holding every name of ``keys``.

        Raises:
            ValueError: naming the type received, or the missing entries.
        """
        if not isinstance(state, dict):
            raise ValueError(f"state must be a dict produced by {type(self).__name__}.state_dict(); "
                             f"got {type(state).__name__}")
        missing = [name for name in keys if name not in state]
        if missing:
            raise ValueError(f"state is missing the entries {missing}")

    def _check_record_trace(self, state: dict[str, Any]) -> None:
        """Refuse ``state["record_trace"]`` unless it is a bool (Python or numpy) equal to this detector's.

        Raises:
            ValueError: on a non-bool (such as the string ``"no"``) or another value.
        """
        flag = state["record_trace"]
        if not isinstance(flag, (bool, np.bool_)) or bool(flag) != self.record_trace:
            raise ValueError(f"state record_trace={flag!r} differs from this detector's "
                             f"record_trace={self.record_trace!r}")

    def _check_history(self, state: dict[str, Any], t: int) -> dict[str, Any]:
        """Check the boundaries and the trace of a state whose value counter is ``t`` (already checked).

        Returns:
            ``{"boundaries": int64 array, each in [0, max(t - 1, 0)], "trace": the checked columns of
            :meth:`TraceColumns.check <curiosity_replay.algos.trace_columns.TraceColumns.check>`, or None
            when no trace is recorded}``.

        Raises:
            ValueError: naming the entry and what was expected.

        Shape:
            boundaries: (number of boundaries,); trace columns: (t,)
        """
        bounds = state["boundaries"]
        if isinstance(bounds, list):
            bounds = np.asarray(bounds, dtype=np.int64)
        boundaries = sc.check_array("boundaries", bounds, "iu", (None,), lo=0, hi=max(t - 1, 0)).astype(np.int64)
        trace = self._tr.check(state.get("trace"), t) if self._tr is not None else None
        return {"boundaries": boundaries, "trace": trace}

    def _load_history(self, parsed: Mapping[str, Any]) -> None:
        """Assign the entries ``t`` (the checked value counter), ``boundaries`` and ``trace`` (those of
        :meth:`_check_history`) of a checked state."""
        self._t = parsed["t"]
        self._boundaries = [int(b) for b in parsed["boundaries"]]
        if self._tr is not None:
            self._tr.load(parsed["trace"])
