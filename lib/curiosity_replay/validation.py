"""Argument checks shared by the whole library: one family of helpers, one message format.

Every constructor and function that takes a value from a user (a buffer's capacity, a detector's n, k, m, a
SAC hyper-parameter, a config field, a schedule's time scale) checks it here. Each helper returns the value
normalised (``int``, ``float``, ``bool``, ``str`` or ``tuple``) and otherwise raises

    ``<name> must be <what is allowed>; got <value!r>[; <hint>]``

as a ``ValueError``, or as whatever ``error`` builds from that message (``experiments.config`` passes
``lambda msg: ConfigError(msg, path)``, a ``ValueError`` subclass that also names the config field). A bad
*type* is a ``ValueError`` too, not a ``TypeError``: the project documents one contract for a bad value.

Not here: checks of a *restored* state before a checkpoint load (:mod:`curiosity_replay.statecheck`), which
name state entries and compare a saved state with a fresh one, and checks that relate several values to
each other (they stay with the object whose invariant they are).

This module is part of the base room: it imports nothing of the project.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Iterable, Mapping
from typing import Any, NoReturn

import numpy as np

#: Builds the exception raised for a message (a ``ValueError`` or a subclass of it).
ErrorFactory = Callable[[str], Exception]

__all__ = ["MAX_SEED", "ErrorFactory", "check_bool", "check_choice", "check_flag", "check_int", "check_real",
           "check_seed", "check_sequence", "fail", "is_int", "is_real"]

#: The largest run seed: seeds are 32-bit, the one bound ``run``, ``sweep``, a RunSpec and the campaign share.
MAX_SEED = 2**32 - 1


def fail(name: str, what: str, value: Any, *, hint: str = "", error: ErrorFactory = ValueError) -> NoReturn:
    """Raise ``error("<name> must be <what>; got <value!r>[; <hint>]")``."""
    raise error(f"{name} must be {what}; got {value!r}" + (f"; {hint}" if hint else ""))


def is_int(value: Any) -> bool:
    """An integer (Python or numpy) that is not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def is_real(value: Any) -> bool:
    """A real number (Python or numpy, integers included) that is not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def check_int(name: str, value: Any, low: int | None = None, high: int | None = None, *, hint: str = "",
              error: ErrorFactory = ValueError) -> int:
    """``value`` as an ``int`` in [low, high] (a None bound is open-ended); bools and floats are refused.

    Example: ``check_int("capacity", 0, 1)`` raises "capacity must be an integer >= 1; got 0".
    """
    if not is_int(value) or (low is not None and int(value) < low) or (high is not None and int(value) > high):
        fail(name, "an integer" + _int_range(low, high), value, hint=hint, error=error)
    return int(value)


def check_seed(name: str, value: Any, *, error: ErrorFactory = ValueError) -> int:
    """``value`` as a run seed: an ``int`` in [0, :data:`MAX_SEED`]."""
    return check_int(name, value, 0, MAX_SEED, hint="seeds are 32-bit", error=error)


def check_real(name: str, value: Any, low: float = -math.inf, high: float = math.inf, *, low_open: bool = False,
               high_open: bool = False, hint: str = "", error: ErrorFactory = ValueError) -> float:
    """``value`` as a finite ``float`` in the interval from low to high (closed unless ``low_open`` /
    ``high_open``); bools, strings, NaN and inf are refused.

    Example: ``check_real("tau", 0, 0.0, 1.0, low_open=True)`` raises
    "tau must be a finite number in (0.0, 1.0]; got 0".
    """
    ok = is_real(value) and math.isfinite(float(value))
    if ok:
        v = float(value)
        ok = (v > low if low_open else v >= low) and (v < high if high_open else v <= high)
    if not ok:
        fail(name, "a finite number" + _real_range(low, high, low_open, high_open), value, hint=hint, error=error)
    return float(value)


def check_bool(name: str, value: Any, *, hint: str = "", error: ErrorFactory = ValueError) -> bool:
    """``value`` itself if it is ``True`` or ``False`` (not 0, 1 or a string)."""
    if not isinstance(value, bool):
        fail(name, "true or false", value, hint=hint, error=error)
    return value


def check_flag(name: str, value: Any) -> bool:
    """:func:`check_bool` that also takes a numpy bool (as a mask's element or a reduction gives it), as a ``bool``.

    A truthy string or number is refused (``with_info="no"`` would have returned a tuple).
    """
    return check_bool(name, bool(value) if isinstance(value, np.bool_) else value)


def check_hours(name: str, hours: Any) -> float:
    """``hours`` as a float if it is a positive finite number of hours (a time budget or limit such as
    ``--hours`` or ``--stop-after``); otherwise a ValueError naming ``name`` and the value, with an example."""
    if isinstance(hours, bool) or not isinstance(hours, (int, float)) or not 0 < hours < math.inf:
        raise ValueError(f"{name} must be a positive number of hours, such as 2.5; got {hours!r}")
    return float(hours)


def check_choice(name: str, value: Any, allowed: Iterable[str], *, hint: str = "",
                 error: ErrorFactory = ValueError) -> str:
    """``value`` if it is one of the strings ``allowed`` (the message lists them)."""
    allowed = tuple(allowed)
    if not isinstance(value, str) or value not in allowed:
        fail(name, f"one of {', '.join(map(repr, allowed))}", value, hint=hint, error=error)
    return value


def check_sequence(name: str, value: Any, length: int | None = None, *, min_length: int = 0, hint: str = "",
                   error: ErrorFactory = ValueError) -> tuple[Any, ...]:
    """``value`` as a tuple: a list-like (not a string, bytes or a mapping) of ``length`` entries, or of at
    least ``min_length`` when no length is given. The entries are the caller's to check."""
    if isinstance(value, (str, bytes, Mapping)) or not isinstance(value, Iterable):
        fail(name, "a list", value, hint=hint, error=error)
    out = tuple(value)
    if length is not None and len(out) != length:
        fail(name, f"a list of {length} entries (it has {len(out)})", value, hint=hint, error=error)
    if len(out) < min_length:
        fail(name, f"a list of at least {min_length} entr{'y' if min_length == 1 else 'ies'}", value, hint=hint,
             error=error)
    return out


def _int_range(low: int | None, high: int | None) -> str:
    if low is None and high is None:
        return ""
    if high is None:
        return f" >= {low}"
    if low is None:
        return f" <= {high}"
    return f" in [{low}, {high}]"


def _real_range(low: float, high: float, low_open: bool, high_open: bool) -> str:
    if math.isinf(low) and math.isinf(high):
        return ""
    if math.isinf(high):
        return f" {'>' if low_open else '>='} {low}"
    if math.isinf(low):
        return f" {'<' if high_open else '<='} {high}"
    return f" in {'(' if low_open else '['}{low}, {high}{')' if high_open else ']'}"
