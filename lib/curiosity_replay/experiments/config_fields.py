"""The error of a bad configuration and the field checks every part of it uses.

:class:`ConfigError` names the config fields involved; the checks are :mod:`curiosity_replay.validation`'s
(one family, one message format for the whole library), wrapped to name the field by its dotted path and to
raise a :class:`ConfigError` carrying that path. The exact arithmetic of the sizes (:func:`_frac_of`,
:func:`_scale_count`) lives here too, so that every caller rounds the same way.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
from decimal import ROUND_HALF_UP, Decimal
from fractions import Fraction
from typing import Any

from curiosity_replay.validation import check_bool, check_choice, check_int, check_real, check_sequence

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A configuration problem the user can fix; the message says what and how.

    Attributes:
        paths: the config fields involved (e.g. ``(("batch_size",), ("buffer_size",))``).
    """

    def __init__(self, message: str, *paths: tuple[str, ...]) -> None:
        super().__init__(message)
        self.paths = paths


def _dotted(path: tuple[str, ...]) -> str:
    return ".".join(path)


def _error(path: tuple[str, ...]) -> Callable[[str], ConfigError]:
    return lambda message: ConfigError(message, path)


def _int(path: tuple[str, ...], value: Any, low: int, high: int | None = None) -> int:
    return check_int(_dotted(path), value, low, high, error=_error(path))


def _real(path: tuple[str, ...], value: Any, low: float, high: float, *, low_open: bool = False,
          high_open: bool = False) -> float:
    return check_real(_dotted(path), value, low, high, low_open=low_open, high_open=high_open, error=_error(path))


def _bool(path: tuple[str, ...], value: Any) -> bool:
    return check_bool(_dotted(path), value, error=_error(path))


def _choice(path: tuple[str, ...], value: Any, allowed: Iterable[str]) -> str:
    return check_choice(_dotted(path), value, allowed, error=_error(path))


def _seq(path: tuple[str, ...], value: Any, length: int | None = None) -> tuple[Any, ...]:
    return check_sequence(_dotted(path), value, length, error=_error(path))


def _set(obj: Any, name: str, value: Any) -> None:
    object.__setattr__(obj, name, value)


def _frac_of(n: int, frac: float) -> int:
    """floor(n · frac) in exact arithmetic, with frac read as the buffers read it (SPEC §3.0)."""
    f = Fraction(frac).limit_denominator(1_000_000)
    return n * f.numerator // f.denominator


def _check_exact_keys(data: Mapping[str, Any], allowed: Iterable[str], where: str,
                      optional: tuple[str, ...] = ()) -> None:
    allowed = tuple(allowed)
    unknown = [k for k in data if k not in allowed]
    if unknown:
        raise ConfigError(f"{where}: unknown key {unknown[0]!r}; allowed keys: {', '.join(allowed)}")
    required = [k for k in allowed if k not in optional]
    missing = [k for k in required if k not in data]
    if missing:
        raise ConfigError(f"{where}: missing key {missing[0]!r}; required keys: {', '.join(required)}")


def _jsonable(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    return x


def _scale_count(n: int, factor: float) -> int:
    """max(1, round(n · factor)) with halves up, exact decimal arithmetic (as scale_time)."""
    return max(1, int((Decimal(int(n)) * Decimal(repr(float(factor)))).quantize(Decimal(1), rounding=ROUND_HALF_UP)))
