"""Checkpoint files that hold tensors and plain data only, and never run code when read.

A checkpoint is written with ``torch.save`` after :func:`encode` has turned every numpy array into a
tagged tensor (``{"__ndarray__": tensor}``, a list of equal arrays into one stacked tensor), so that the
file holds nothing but tensors, dicts, lists, tuples, str, int, float, bool and None. It is read with
``torch.load(weights_only=True)``, whose unpickler refuses every global outside a fixed allowlist, so a
crafted file cannot call ``os.system`` (or anything) through ``__reduce__``.

Checkpoints of the earlier format (pickled numpy arrays and a ``RunLogs`` object) still resume
bit-identically: :data:`LEGACY_GLOBALS` allows exactly the four numpy reconstruction globals such a
file holds and :func:`read` takes the classes the caller names (``RunLogs``, a plain dataclass whose
fields are restored by ``__dict__.update``; nothing is called). Every value is validated afterwards
by the ``load_state_dict`` of the object it belongs to.

Anything unreadable (truncated, empty, random bytes, a disallowed global) raises
:class:`CheckpointError`; :func:`move_aside` renames such a file so that the run can start over.
"""

from __future__ import annotations

import io
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch

#: Written into every checkpoint of this format; files without it are of the first (pickled numpy) format.
FORMAT = 2
ARRAY_TAG = "__ndarray__"
SCALAR_TAG = "__npscalar__"
ARRAY_LIST_TAG = "__ndarray_list__"
_TAGS = (ARRAY_TAG, SCALAR_TAG, ARRAY_LIST_TAG)
_PLAIN = (str, int, float, bool, type(None))


def _numpy_reconstruct() -> Any:
    # numpy >= 2 pickles arrays through numpy._core; numpy 1 through numpy.core.
    try:
        from numpy._core.multiarray import _reconstruct
    except ImportError:  # pragma: no cover - numpy 1
        from numpy.core.multiarray import _reconstruct  # type: ignore[no-redef]
    return _reconstruct


#: Numeric dtypes a first-format checkpoint's arrays may have (their dtype classes are restored by BUILD).
_LEGACY_DTYPES = ("bool", "int8", "int16", "int32", "int64", "uint8", "uint16", "uint32", "uint64",
                  "float16", "float32", "float64")
#: What a first-format checkpoint needs beyond weights_only's defaults: numpy arrays (their reconstruct
#: function, class, dtype and dtype classes) and ``bytes`` (the data of an empty array under pickle protocol 2).
LEGACY_GLOBALS: tuple[Any, ...] = (_numpy_reconstruct(), np.ndarray, np.dtype, bytes,
                                   *(type(np.dtype(name)) for name in _LEGACY_DTYPES))


class CheckpointError(ValueError):
    """A checkpoint file is unreadable, of an unknown format, or holds something other than plain data."""


# -------------------------------------------------------------------------------------------- encode
def _to_tensor(arr: np.ndarray) -> torch.Tensor:
    if arr.dtype.hasobject:
        raise TypeError(f"arrays of dtype {arr.dtype} cannot be checkpointed (numbers and bools only)")
    # A copy: the checkpoint must not alias (or keep alive) live buffers; bits are preserved exactly.
    return torch.from_numpy(np.array(arr, copy=True, order="C"))


def encode(obj: Any) -> Any:
    """``obj`` with every numpy array / scalar replaced by a tagged tensor; raises TypeError on anything
    that is not a tensor, numpy value, dict with str keys, list, tuple or plain scalar."""
    if isinstance(obj, np.ndarray):
        return {ARRAY_TAG: _to_tensor(obj)}
    if isinstance(obj, np.generic):
        return {SCALAR_TAG: _to_tensor(np.asarray(obj))}
    if isinstance(obj, torch.Tensor):
        return obj.detach().clone()
    if isinstance(obj, _PLAIN):
        return obj
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise TypeError(f"checkpoint dict keys must be str; got {[k for k in obj if not isinstance(k, str)]}")
        return {k: encode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        # Many equal-shaped rows (a per-step log) as one tensor: one storage instead of one per row.
        if len(obj) > 1 and all(isinstance(x, np.ndarray) for x in obj):
            first = obj[0]
            if all(x.shape == first.shape and x.dtype == first.dtype for x in obj):
                return {ARRAY_LIST_TAG: _to_tensor(np.stack(obj))}
        return [encode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(encode(v) for v in obj)
    raise TypeError(f"cannot checkpoint a {type(obj).__module__}.{type(obj).__qualname__}; "
                    "checkpoints hold tensors, numpy arrays and plain data only")


def decode(obj: Any) -> Any:
    """Inverse of :func:`encode`: tagged tensors back to numpy arrays (bit-identical copies)."""
    if isinstance(obj, dict):
        if len(obj) == 1 and next(iter(obj)) in _TAGS:
            tag, value = next(iter(obj.items()))
            if not isinstance(value, torch.Tensor):
                raise CheckpointError(f"checkpoint entry {tag} holds a {type(value).__name__}, not a tensor")
            arr = value.numpy().copy()
            if tag == SCALAR_TAG:
                return arr[()]
            return list(arr) if tag == ARRAY_LIST_TAG else arr
        return {k: decode(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [decode(v) for v in obj]
    if isinstance(obj, tuple):
        return tuple(decode(v) for v in obj)
    return obj


# ------------------------------------------------------------------------------------------ file I/O
def dumps(state: dict[str, Any]) -> bytes:
    """The bytes of a checkpoint holding ``state`` (tagged with :data:`FORMAT`)."""
    buf = io.BytesIO()
    torch.save({"format": FORMAT, "state": encode(state)}, buf)
    return buf.getvalue()


def read(path: Path, legacy_classes: tuple[type, ...] = ()) -> dict[str, Any]:
    """Load a checkpoint without executing anything it contains.

    Args:
        legacy_classes: plain-data classes a first-format file may hold (restored by ``__dict__`` update,
            never called); the caller converts them.

    Raises:
        CheckpointError: the file is empty, truncated, not a torch file, refers to a global outside the
            allowlist (a crafted ``__reduce__``), or does not hold a dict.
    """
    try:
        with torch.serialization.safe_globals([*LEGACY_GLOBALS, *legacy_classes]):
            raw = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # noqa: BLE001 - torch raises many kinds for a damaged or hostile file
        raise CheckpointError(f"unreadable ({type(err).__name__}: {_reason(err)})") from err
    if not isinstance(raw, dict):
        raise CheckpointError(f"holds a {type(raw).__name__}, not a checkpoint dict")
    if "format" not in raw:
        return raw  # the first format: the state itself, numpy arrays as arrays
    if raw.get("format") != FORMAT or not isinstance(raw.get("state"), dict):
        raise CheckpointError(f"has format {raw.get('format')!r}; this code reads formats 1 and {FORMAT}")
    return decode(raw["state"])


def _reason(err: Exception) -> str:
    """The informative line of a torch.load error (weights_only's own message is many lines of advice)."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    for i, line in enumerate(lines):
        if line.startswith("WeightsUnpickler error") and i + 1 < len(lines):
            return lines[i + 1][:200]
    return (lines[0] if lines else "no message")[:200]


def move_aside(path: Path) -> Path:
    """Rename ``path`` to ``<name>.corrupt-<UTC timestamp>`` next to it (a counter if taken); return it."""
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    target = path.with_name(f"{path.name}.corrupt-{stamp}")
    n = 1
    while target.exists():
        target = path.with_name(f"{path.name}.corrupt-{stamp}-{n}")
        n += 1
    path.replace(target)
    return target
