"""The checks and readers of one vectorised SB3 step for
:class:`~curiosity_replay.integrations.sb3.CuriosityReplayBuffer`: the arrays SB3's ``ReplayBuffer.add`` hands
over (one row per env) and the per-env ``infos``, each refused with a message naming the env and the fix
before any row of the step is stored.

It imports neither SB3 nor torch: the checks are numpy alone.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from curiosity_replay.algos.buffers.storage import FLOAT32_OVERFLOW
from curiosity_replay.validation import check_int, check_real, fail


def zero_one_flags(name: str, value: Any, shape: tuple[int, ...], what: str, hint: str) -> np.ndarray:
    """``value`` as bools of ``shape``: booleans or 0 / 1 only, as SB3's ``dones * (1 - timeouts)`` reads them
    (``bool()`` would take 0.3, NaN or "no" for True)."""
    flags = np.asarray(value)
    if flags.shape != shape or flags.dtype.kind not in "biuf" or not ((flags == 0) | (flags == 1)).all():
        fail(name, what, value, hint=hint)
    return flags.astype(bool)


def done_flags(done: Any, n: int) -> np.ndarray:
    """``done`` as n termination flags."""
    return zero_one_flags("done", per_env("done", np.asarray(done), n), (n,), "one boolean (or 0 / 1) per env",
                     "pass the VecEnv's dones as SB3 does")


def env_rows(name: str, value: Any, n: int, shape: tuple[int, ...], dim: int) -> np.ndarray:
    """``value`` as (n, dim) float32 rows, refused unless it has the shape SB3 hands over.

    Shape:
        value: (n, *shape) or already flat (n, dim); n = 1 also takes ``shape`` or (dim,) -> (n, dim)
    """
    arr = np.asarray(value, np.float32)
    if arr.shape not in ((n, *shape), (n, dim)) and not (n == 1 and arr.shape in (shape, (dim,))):
        # A reshape by size alone would take a transposed (dim, n) array, mixing the envs' rows.
        flat = f" or {(n, dim)}" if (n, *shape) != (n, dim) else ""
        raise ValueError(f"{name} has shape {arr.shape}; expected {(n, *shape)}{flat}: n_envs={n} rows of the "
                         f"space's shape {shape}, as SB3's VecEnv hands them over")
    return arr.reshape(n, dim)


def per_env(name: str, arr: np.ndarray, n: int) -> np.ndarray:
    """``arr`` as (n,) once it holds one value per env, in any shape of n elements (SB3 takes (n,) and (n, 1))."""
    if arr.size != n:
        raise ValueError(f"{name} has shape {arr.shape}; expected ({n},), one value per env (n_envs={n})")
    return arr.reshape(n)


def check_finite(rows: dict[str, np.ndarray]) -> None:
    """Refuse a vectorised step with a NaN or inf (or a float32 overflow) in any env's row before any row is
    stored: the buffer checks each row only as it stores it, after the rows of the envs before it.

    Shape:
        rows: field name -> (n, ...) float32 array, first axis the env
    """
    # One float64 sum per field is non-finite iff an element is (finite float32 values cannot overflow it).
    if all(math.isfinite(float(arr.sum(dtype=np.float64))) for arr in rows.values()):
        return
    for name, arr in rows.items():
        bad = ~np.isfinite(arr.reshape(len(arr), -1)).all(axis=1)
        if bad.any():
            raise ValueError(f"{name} of env {int(np.flatnonzero(bad)[0])} holds NaN or inf (or values beyond "
                             "float32); every stored value must be finite, so no row of the step is stored")


def read_truncated(info: dict[str, Any], env: int) -> bool:
    """Env ``env``'s ``info["TimeLimit.truncated"]`` (False where it reports none), checked before storing."""
    return bool(zero_one_flags(f"info['TimeLimit.truncated'] of env {env}", info.get("TimeLimit.truncated", False), (),
                          "a boolean (or 0 / 1)", "True where the time limit cut the episode, as Gymnasium's "
                          "TimeLimit and SB3's VecEnvs report it"))


def read_task_value(info: dict[str, Any], env: int) -> float | None:
    """Env ``env``'s ``info["task_value"]`` (None where it reports none), checked before the step is stored."""
    value = info.get("task_value")
    if value is None:
        return None
    # A real number only: float() would take "1.2" or True, and a NaN or inf would fail mid-step in the storage.
    out = check_real(f"info['task_value'] of env {env}", value,
                     hint="the task's parameter, as the curiosity_replay envs report it")
    if abs(out) >= FLOAT32_OVERFLOW:
        fail(f"info['task_value'] of env {env}", "a finite number in float32 (the buffers store it so)", value)
    return out


def read_schedule_step(info: dict[str, Any], env: int) -> int | None:
    """Env ``env``'s ``info["schedule_step"]`` (None where it reports none), checked before the step is stored."""
    if "schedule_step" not in info:
        return None
    # An int only: resume_schedule hands it back to the env as the step to continue from.
    return check_int(f"info['schedule_step'] of env {env}", info["schedule_step"], 0,
                     hint="the drifting env's step count, as ScheduledEnv reports it")


def check_one_task(tasks: list[int]) -> None:
    """Refuse an oracle step whose envs are on different tasks."""
    if len(set(tasks)) > 1:
        # The rows of one add are consecutive in the stream, so every row would be a task change: a
        # sub-reservoir each, until the per-sub-reservoir cap is 0 and the oracle stores nothing new.
        raise ValueError(f"kind='oracle' got task ids {tasks} from the {len(tasks)} envs of one step; the oracle "
                         "splits its one stream at each task change, so envs on different tasks make every row a "
                         "change and it soon stores no new row; run one task across the envs at a time, or use a "
                         "detector-based kind such as 'hrbts'")
