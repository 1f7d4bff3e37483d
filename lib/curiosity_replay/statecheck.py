"""Checks that a saved state is whole and sane before any of it is assigned.

Every ``load_state_dict`` of the library (buffers, storage, policies, detector, SAC, curiosity ensemble)
validates the complete state first and assigns only when all of it passed, so a rejected state leaves the
object untouched (README, "Bad input ... leaves the buffer untouched"). These helpers raise ``ValueError``
naming the entry (a dotted path) and what was expected.

This stays apart from :mod:`curiosity_replay.validation` (the argument checks): a restored state is checked
as a whole against a fresh state of the loading object (:func:`check_like`: keys, lengths, dtypes, shapes,
finiteness), with every message naming the state entry; only the scalar checks are validation's, reused.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from curiosity_replay import validation


def check_int(path: str, value: Any, lo: int | None = 0, hi: int | None = None) -> int:
    """``value`` as an int in [lo, hi] (None: unbounded); a bool or a float is refused."""
    return validation.check_int(_entry(path), value, lo, hi)


def check_real(path: str, value: Any, finite: bool = True) -> float:
    """``value`` as a float; with ``finite``, NaN and inf are refused."""
    if finite:
        return validation.check_real(_entry(path), value)
    if not validation.is_real(value):
        validation.fail(_entry(path), "a real number", value)
    return float(value)


def _entry(path: str) -> str:
    return f"state entry {path!r}"


def check_array(path: str, value: Any, kinds: str, shape: tuple[int | None, ...] | None = None, *,
                finite: bool = False, lo: float | None = None, hi: float | None = None) -> np.ndarray:
    """``value`` as a numpy array of a dtype kind in ``kinds`` (e.g. ``"iu"``, ``"f"``, ``"b"``), of ``shape``
    (None entries match any length), optionally finite and within [lo, hi]."""
    if not isinstance(value, np.ndarray):
        raise ValueError(f"state entry {path!r} must be a numpy array; got {type(value).__name__}")
    if value.dtype.kind not in kinds:
        raise ValueError(f"state entry {path!r} has dtype {value.dtype}; expected kind {kinds!r}")
    if shape is not None and (value.ndim != len(shape) or any(s is not None and d != s
                                                               for d, s in zip(value.shape, shape))):
        raise ValueError(f"state entry {path!r} has shape {value.shape}; expected {shape}")
    if value.size:
        if finite and value.dtype.kind == "f" and not np.isfinite(value).all():
            raise ValueError(f"state entry {path!r} holds NaN or inf; every value must be finite")
        if lo is not None and value.min() < lo:
            raise ValueError(f"state entry {path!r} holds {value.min()}, below the minimum {lo}")
        if hi is not None and value.max() > hi:
            raise ValueError(f"state entry {path!r} holds {value.max()}, above the maximum {hi}")
    return value


def check_keys(path: str, state: Any, keys: set[str] | tuple[str, ...]) -> dict[str, Any]:
    """``state`` as a dict holding (at least) ``keys``."""
    if not isinstance(state, dict):
        raise ValueError(f"state entry {path!r} must be a dict; got {type(state).__name__}")
    missing = sorted(set(keys) - set(state))
    if missing:
        raise ValueError(f"state entry {path!r} is missing {missing}")
    return state


def check_bit_generator_state(path: str, state: Any, kind: str = "PCG64") -> None:
    """A numpy ``bit_generator.state`` dict, checked by loading it into a scratch generator."""
    if not isinstance(state, dict) or state.get("bit_generator") != kind:
        raise ValueError(f"state entry {path!r} must be a numpy {kind} bit-generator state dict")
    try:
        getattr(np.random, kind)().state = state
    except (TypeError, ValueError, KeyError, OverflowError) as err:
        raise ValueError(f"state entry {path!r} is not a valid {kind} state ({err})") from None


def check_like(path: str, saved: Any, mine: Any, finite: bool = True) -> None:
    """``saved`` has the structure of ``mine`` (a freshly produced state of the loading object): same dict
    keys, list lengths, tensor / array dtypes and shapes (floating ones finite), and scalar types."""
    import torch  # here, so that the buffers (which use the other checks) do not import torch

    if isinstance(mine, torch.Tensor):
        if not isinstance(saved, torch.Tensor) or saved.dtype != mine.dtype or saved.shape != mine.shape:
            got = f"{saved.dtype} {tuple(saved.shape)}" if isinstance(saved, torch.Tensor) else type(saved).__name__
            raise ValueError(f"state entry {path!r} must be a {mine.dtype} tensor of shape {tuple(mine.shape)}; "
                             f"got {got}")
        if finite and saved.is_floating_point() and not bool(torch.isfinite(saved).all()):
            raise ValueError(f"state entry {path!r} holds NaN or inf; every value must be finite")
    elif isinstance(mine, np.ndarray):
        check_array(path, saved, mine.dtype.kind, mine.shape, finite=finite)
    elif isinstance(mine, dict):
        check_keys(path, saved, tuple(mine))
        for key, value in mine.items():
            check_like(f"{path}.{key}", saved[key], value, finite)
    elif isinstance(mine, (list, tuple)):
        if not isinstance(saved, (list, tuple)) or len(saved) != len(mine):
            raise ValueError(f"state entry {path!r} must be a sequence of {len(mine)} entries")
        for i, (s, m) in enumerate(zip(saved, mine)):
            check_like(f"{path}[{i}]", s, m, finite)
    elif isinstance(mine, bool):
        if not isinstance(saved, (bool, np.bool_)):
            raise ValueError(f"state entry {path!r} must be a bool; got {saved!r}")
    elif isinstance(mine, numbers.Integral):
        check_int(path, saved, lo=None)
    elif isinstance(mine, numbers.Real):
        check_real(path, saved, finite=finite and math.isfinite(float(mine)))
    elif mine is None or isinstance(mine, str):
        if type(saved) is not type(mine):
            raise ValueError(f"state entry {path!r} must be {mine!r}-like; got {saved!r}")


def check_dtypes(path: str, state: Mapping[str, Any], expected: Mapping[str, np.dtype[Any]], *,
                 writer: str = "the buffer", source: str = "ReplayBuffer.state_dict") -> None:
    """Each array of ``state`` named in ``expected`` has exactly that dtype, the one its ``state_dict`` writes (the
    one rule for every state of the buffers: the storage, the arrival counter, the policies' heaps and rings, and the
    task-similarity probe).

    Loading casts into the writer's arrays (or through ``float`` / ``int``), so a wider dtype would overflow or wrap
    silently (float64 1e39 -> inf in float32, float128 1e400 -> inf in float64, uint64 2**63 -> negative in int64);
    a narrower one is refused too: a state holds exactly what its writer writes. A value that is not an array is
    left to :func:`check_array`, which names it.

    Raises:
        ValueError: naming the entry (``<path>.<name>``), the dtype found and the one expected.
    """
    prefix = f"{path}." if path else ""
    for name, dtype in expected.items():
        value = state[name]
        if isinstance(value, np.ndarray) and value.dtype != dtype:
            raise ValueError(f"state entry '{prefix}{name}' has dtype {value.dtype}; expected {dtype}, the dtype "
                             f"{writer} writes (pass a state from {source}, its arrays unconverted)")
