"""Preallocated struct-of-arrays storage shared by every replay buffer.

Every buffer owns exactly one :class:`Storage`. Policies (FIFO ring, keyed reservoir, MTR cascade,
task-separated reservoir) never copy rows between parts: they hand slot indices around, and sampling is
one vectorised gather (DESIGN.md, "Buffers: one storage, small policies"; SPEC §3.1).

Besides the five learning fields, each row carries fields no policy may read for decisions
(SPEC §3.0, §2 t): the ground-truth ``task`` id, the global ``step`` and the environment ``param``.
``step`` is for analysis: the composition's mean age, the step of each logged boundary and of each
offered transition in the task-separated trace; only the ``oracle`` buffer's forced boundaries
(``oracle_boundaries``, a test and ablation hook) are placed by it. Ties among equal keys are broken by
the buffer's own arrival counter, never by ``step``. ``curiosity`` is read only by the curiosity-driven
policies.

One contract for what may be stored. :func:`make_row` (one transition, the per-env-step hot path) and
:func:`make_transitions` (one or a batch) accept and refuse exactly the same values: real numeric
learning fields that are finite *after* the cast to their float32 storage (a float64 ``1e39`` overflows
to inf and is refused), ``terminated`` a bool or a number equal to 0 or 1, ``task`` and ``step``
integers or integer-valued floats (not bools) in the range of their int16 / int64 storage,
``curiosity`` finite and ``param`` finite in float32, each or ``None`` (stored as NaN, "not given").
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc

#: One validated transition as the policies pass it to :meth:`Storage.write`: the packed float32 learning
#: row (obs | action | reward | next_obs | terminated), then curiosity, task, step and param.
Row = tuple[np.ndarray, float, int, int, float]

LEARNING_FIELDS = ("obs", "action", "reward", "next_obs", "terminated")

#: dtype of every stored field, in storage order.
FIELD_DTYPES: dict[str, type[np.generic]] = {
    "obs": np.float32,
    "action": np.float32,
    "reward": np.float32,
    "next_obs": np.float32,
    "terminated": np.bool_,
    "curiosity": np.float64,
    "task": np.int16,
    "step": np.int64,
    "param": np.float32,
}


@dataclass(frozen=True)
class Batch:
    """A training batch, as every buffer's ``sample`` returns it.

    Shape:
        obs, next_obs: (B, obs_dim) float32
        action: (B, act_dim) float32, the executed environment action
        reward: (B,) float32
        terminated: (B,) bool; 1 means no bootstrap (SPEC §2 g)
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray

    def __len__(self) -> int:
        return int(self.reward.shape[0])


@dataclass(frozen=True)
class Transitions:
    """k validated transitions on their way into a buffer (all fields of :data:`FIELD_DTYPES`).

    Shape:
        obs, next_obs: (k, obs_dim); action: (k, act_dim); every other field: (k,)
    """

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    curiosity: np.ndarray
    task: np.ndarray
    step: np.ndarray
    param: np.ndarray

    def __len__(self) -> int:
        return int(self.step.shape[0])

    def row(self, i: int) -> Row:
        packed = np.concatenate([self.obs[i], self.action[i], self.reward[i : i + 1], self.next_obs[i],
                                 self.terminated[i : i + 1]]).astype(np.float32)
        return (packed, float(self.curiosity[i]), int(self.task[i]), int(self.step[i]), float(self.param[i]))


def _vector(name: str, value: Any, dim: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf":
        raise ValueError(f"{name} has dtype {arr.dtype}; expected a real numeric array (integer or floating point)")
    if arr.shape != (dim,):
        raise ValueError(f"{name} has shape {arr.shape}; expected ({dim},) for one transition")
    return arr


def _scalar(name: str, value: Any, kind: str) -> Any:
    """A Python scalar of ``kind`` ('real', 'int' or 'bool') from a Python/numpy scalar or 0-d array."""
    if isinstance(value, np.ndarray):
        if value.ndim != 0:
            raise ValueError(f"{name} has shape {value.shape}; expected a scalar for one transition")
        value = value[()]
    if kind == "bool":
        # A number equal to 0 or 1 counts, as in a batch (``np.isin(terminated, (0, 1))``): 1.0 is accepted.
        if isinstance(value, (bool, np.bool_)) or (isinstance(value, numbers.Real) and value in (0, 1)):
            return bool(value)
        raise ValueError(f"terminated must be a bool (or 0/1); got {value!r}")
    if kind == "int":
        # Bools are refused, as a batch refuses a bool array; an integer-valued float is accepted, as there.
        if not isinstance(value, (bool, np.bool_)):
            if isinstance(value, numbers.Integral):
                return int(value)
            if isinstance(value, numbers.Real) and float(value).is_integer():
                return int(float(value))
        raise ValueError(f"{name} must be an integer; got {value!r}")
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a real number; got {value!r} ({type(value).__name__})")
    if isinstance(value, int) and not -(2**63) <= value < 2**64:
        # numpy holds no such int (np.asarray makes an object array of it), so a batch refuses it too.
        raise ValueError(f"{name} is an integer beyond int64 and uint64; got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} is {out}; it must be finite" +
                         (" (pass curiosity=None if it was not computed)" if name == "curiosity" else ""))
    return out


_TASK_MAX = int(np.iinfo(np.int16).max)
_STEP_MAX = int(np.iinfo(np.int64).max)
#: The smallest magnitude that rounds to inf in float32 (round to nearest even): float32's largest finite
#: value 2**128 - 2**104 plus half its ulp (2**104).
FLOAT32_OVERFLOW = float(2**128 - 2**103)


def make_row(obs_dim: int, act_dim: int, obs: Any, action: Any, reward: Any, next_obs: Any, terminated: Any,
             task: Any, step: Any, curiosity: Any, param: Any) -> Row:
    """Validate one transition (obs of shape (obs_dim,)) cheaply: this is the per-env-step hot path.

    Raises:
        ValueError: as :func:`make_transitions`.
    """
    task_i = _scalar("task", task, "int")
    if not 0 <= task_i <= _TASK_MAX:
        raise ValueError(f"task must be an integer id in [0, {_TASK_MAX}]; got {task_i}")
    step_i = _scalar("step", step, "int")
    if step_i < 0:
        raise ValueError(f"step must be >= 0 (the global env step index); got {step_i}")
    if step_i > _STEP_MAX:
        raise ValueError(f"step must be <= {_STEP_MAX} (it is stored as int64); got {step_i}")
    s, a = obs_dim, act_dim
    packed = np.empty(2 * s + a + 2, np.float32)
    packed[:s] = _vector("obs", obs, s)
    packed[s : s + a] = _vector("action", action, a)
    packed[s + a] = _scalar("reward", reward, "real")
    packed[s + a + 1 : 2 * s + a + 1] = _vector("next_obs", next_obs, s)
    packed[-1] = _scalar("terminated", terminated, "bool")
    # One float64 sum is NaN/inf iff some element is (or overflowed float32): cheaper than isfinite().all().
    if not math.isfinite(float(packed.sum(dtype=np.float64))):
        for name, part in (("obs", packed[:s]), ("action", packed[s : s + a]), ("reward", packed[s + a : s + a + 1]),
                           ("next_obs", packed[s + a + 1 : 2 * s + a + 1])):
            if not np.isfinite(part).all():
                raise ValueError(f"{name} holds NaN or inf (or values beyond float32); "
                                 "every stored value must be finite")
    return (
        packed,
        math.nan if curiosity is None else _scalar("curiosity", curiosity, "real"),
        task_i,
        step_i,
        math.nan if param is None else _param32(param),
    )


def _param32(param: Any) -> float:
    """``param``, refused when its float32 storage would hold inf (:meth:`Storage.check_state` refuses inf).

    A magnitude test, not a cast: casting would warn about the overflow before refusing it."""
    out = _scalar("param", param, "real")
    if abs(out) >= FLOAT32_OVERFLOW:
        raise ValueError(f"param is {param!r}, beyond float32; it must be finite in float32")
    return out


def _as_numeric(name: str, value: Any, allow_bool: bool = False) -> np.ndarray:
    arr = np.asarray(value)
    kind = arr.dtype.kind
    allowed = "biuf" if allow_bool else "iuf"
    if kind not in allowed:
        raise ValueError(
            f"{name} has dtype {arr.dtype}; expected a real numeric array "
            f"({'bool, ' if allow_bool else ''}integer or floating point)"
        )
    return arr


def _check_ids(task_arr: np.ndarray, step_arr: np.ndarray) -> None:
    """``task`` and ``step`` hold integers: step in [0, 2**63 - 1] (int64), task an int16 id >= 0.

    Raises:
        ValueError: naming the field and the range it must lie in.
    """
    for name, arr in (("task", task_arr), ("step", step_arr)):
        if arr.dtype.kind == "f" and not (np.isfinite(arr).all() and np.array_equal(arr, np.round(arr))):
            raise ValueError(f"{name} must hold integers; got {arr!r}")
    if (step_arr < 0).any():
        raise ValueError("step must be >= 0 (the global env step index)")
    # A float is compared with 2**63 itself: 2**63 - 1 rounds up to 2**63 as a float.
    if (step_arr >= 2.0**63).any() if step_arr.dtype.kind == "f" else (step_arr > _STEP_MAX).any():
        raise ValueError(f"step must be <= {_STEP_MAX} (it is stored as int64)")
    info = np.iinfo(np.int16)
    if (task_arr < 0).any() or (task_arr > info.max).any():
        raise ValueError(f"task must be an integer id in [0, {info.max}]; got {task_arr!r}")


def _to_storage_floats(obs: np.ndarray, action: np.ndarray, next_obs: np.ndarray, reward: np.ndarray,
                       param: np.ndarray | None, k: int) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The float32 fields of a batch of ``k``, cast and then checked finite; ``param`` (``None``: NaN rows).

    Raises:
        ValueError: a field holds NaN or inf, or a value beyond float32.
    """
    # Cast first, then check: a float64 beyond float32 is stored as inf, so it is refused as make_row refuses it
    # (the overflow warning of the cast is silenced because the refusal says it). The scalar fields reward and
    # param go through float64 as make_row's float() does, so a large integer is rounded the same way (an
    # int64 cast straight to float32 can round differently from one rounded to float64 first).
    with np.errstate(over="ignore"):
        learning = {"obs": obs.astype(np.float32), "action": action.astype(np.float32),
                    "next_obs": next_obs.astype(np.float32), "reward": reward.astype(np.float64).astype(np.float32)}
        param32 = (np.full(k, np.nan, np.float32) if param is None
                   else param.astype(np.float64).astype(np.float32))
    for name, arr in learning.items():
        if not np.isfinite(arr).all():
            raise ValueError(f"{name} holds NaN or inf (or values beyond float32); every stored value must be finite")
    if param is not None and not np.isfinite(param32).all():
        raise ValueError("param holds NaN or inf (or values beyond float32); it must be finite in float32 "
                         "(pass param=None if there is none)")
    return learning, param32


def make_transitions(
    obs_dim: int,
    act_dim: int,
    obs: Any,
    action: Any,
    reward: Any,
    next_obs: Any,
    terminated: Any,
    *,
    task: Any,
    step: Any,
    curiosity: Any = None,
    param: Any = None,
) -> Transitions:
    """Validate one transition or a batch of them and convert to storage dtypes.

    A single transition has ``obs`` of shape (obs_dim,) and scalar ``reward``; a batch of k has
    ``obs`` of shape (k, obs_dim) and every per-transition field of shape (k,) (scalars broadcast).

    Raises:
        ValueError: naming the field, its shape or dtype, and what was expected. Nothing is stored.
    """
    obs_arr = _as_numeric("obs", obs)
    single = obs_arr.ndim == 1
    if obs_arr.ndim not in (1, 2) or obs_arr.shape[-1] != obs_dim:
        raise ValueError(
            f"obs has shape {obs_arr.shape}; expected ({obs_dim},) for one transition "
            f"or (k, {obs_dim}) for a batch of k"
        )
    k = 1 if single else obs_arr.shape[0]
    if k == 0:
        raise ValueError("obs holds 0 transitions; add at least one")

    def rows(name: str, value: Any, dim: int) -> np.ndarray:
        arr = _as_numeric(name, value)
        expected = (dim,) if single else (k, dim)
        if arr.shape != expected:
            raise ValueError(f"{name} has shape {arr.shape}; expected {expected} to match obs {obs_arr.shape}")
        return arr.reshape(k, dim)

    def per_row(name: str, value: Any, allow_bool: bool = False) -> np.ndarray:
        arr = _as_numeric(name, value, allow_bool=allow_bool)
        if arr.ndim == 0:
            return np.broadcast_to(arr, (k,))
        if arr.shape != (k,):
            expected = "a scalar" if single else f"a scalar or shape ({k},)"
            raise ValueError(f"{name} has shape {arr.shape}; expected {expected} to match obs {obs_arr.shape}")
        return arr

    action_arr = rows("action", action, act_dim)
    next_obs_arr = rows("next_obs", next_obs, obs_dim)
    reward_arr = per_row("reward", reward)
    term_arr = per_row("terminated", terminated, allow_bool=True)
    if term_arr.dtype.kind != "b" and not np.isin(term_arr, (0, 1)).all():
        raise ValueError("terminated must be boolean (or 0/1); got other values")
    task_arr = per_row("task", task)
    step_arr = per_row("step", step)
    _check_ids(task_arr, step_arr)
    if curiosity is None:
        cur_arr = np.full(k, np.nan)
    else:
        cur_arr = per_row("curiosity", curiosity)
        if not np.isfinite(cur_arr).all():
            raise ValueError("curiosity must be finite; got NaN or inf (pass curiosity=None if it was not computed)")
    param_arr = None if param is None else per_row("param", param)
    learning, param32 = _to_storage_floats(obs_arr.reshape(k, obs_dim), action_arr, next_obs_arr, reward_arr,
                                           param_arr, k)
    return Transitions(
        obs=learning["obs"],
        action=learning["action"],
        reward=learning["reward"],
        next_obs=learning["next_obs"],
        terminated=term_arr.astype(np.bool_),
        curiosity=cur_arr.astype(np.float64),
        task=task_arr.astype(np.int16),
        step=step_arr.astype(np.int64),
        param=param32,
    )


class Storage:
    """Preallocated storage over ``capacity`` slots with a stack of free slots.

    The five learning fields of a slot live side by side in one float32 row of ``rows``
    (obs | action | reward | next_obs | terminated), so a batch is one gather of B contiguous rows:
    random sampling touches ~3 cache lines per transition instead of one per field. ``obs``,
    ``action``, ``reward``, ``next_obs`` and ``terminated`` are column views into ``rows``. The
    analysis fields (``curiosity``, ``task``, ``step``, ``param``) are separate arrays.

    Policies call :meth:`take_slot` for an arriving transition and :meth:`free_slot` when they drop
    one. Slots are handed out lowest first, so a buffer that never drops anything fills 0, 1, 2, ...

    Shape:
        rows: (capacity, 2·obs_dim + act_dim + 2) float32
        obs, next_obs: (capacity, obs_dim); action: (capacity, act_dim); other fields: (capacity,)
    """

    def __init__(self, capacity: int, obs_dim: int, act_dim: int) -> None:
        self.capacity = capacity
        self.obs_dim = obs_dim
        self.act_dim = act_dim
        s, a = obs_dim, act_dim
        self.rows = np.zeros((capacity, 2 * s + a + 2), np.float32)
        self.obs = self.rows[:, :s]
        self.action = self.rows[:, s : s + a]
        self.reward = self.rows[:, s + a]
        self.next_obs = self.rows[:, s + a + 1 : 2 * s + a + 1]
        self.terminated = self.rows[:, 2 * s + a + 1]  # 0.0 / 1.0
        self.curiosity = np.full(capacity, np.nan, np.float64)
        self.task = np.zeros(capacity, np.int16)
        self.step = np.zeros(capacity, np.int64)
        self.param = np.full(capacity, np.nan, np.float32)
        # Free slots as a stack; the top (end) is the lowest index so fills are contiguous.
        self._free: list[int] = list(range(capacity - 1, -1, -1))

    @property
    def n_free(self) -> int:
        return len(self._free)

    def take_slot(self) -> int:
        return self._free.pop()

    def free_slot(self, slot: int) -> None:
        self._free.append(slot)

    def write(self, slot: int, row: Row) -> None:
        """Write one validated transition into ``slot``."""
        self.rows[slot], self.curiosity[slot], self.task[slot], self.step[slot], self.param[slot] = row

    def write_many(self, slots: np.ndarray, tr: Transitions) -> None:
        """Write all rows of ``tr`` into distinct ``slots`` (shape (k,)) in one gather-scatter."""
        for name in FIELD_DTYPES:
            getattr(self, name)[slots] = getattr(tr, name)

    def gather(self, slots: np.ndarray) -> Batch:
        """The training batch at ``slots`` (shape (B,), any order, repeats allowed)."""
        got = self.rows.take(slots, axis=0)
        s, a = self.obs_dim, self.act_dim
        return Batch(
            obs=np.ascontiguousarray(got[:, :s]),
            action=np.ascontiguousarray(got[:, s : s + a]),
            reward=np.ascontiguousarray(got[:, s + a]),
            next_obs=np.ascontiguousarray(got[:, s + a + 1 : 2 * s + a + 1]),
            terminated=got[:, 2 * s + a + 1] != 0.0,
        )

    _STATE_FIELDS = ("rows", "curiosity", "task", "step", "param")
    _FREE_DTYPE = np.dtype(np.int64)

    def state_dict(self) -> dict[str, Any]:
        state: dict[str, Any] = {name: getattr(self, name).copy() for name in self._STATE_FIELDS}
        state["free"] = np.asarray(self._free, self._FREE_DTYPE)
        return state

    def check_state(self, state: dict[str, Any]) -> None:
        """Validate a :meth:`state_dict` whole: dtypes (exactly those :meth:`state_dict` writes), shapes (same
        capacity, obs_dim and act_dim), finite learning rows with 0/1 ``terminated``, no inf curiosity or param
        (NaN marks "not given"), task ids in the int16 range, steps >= 0, and distinct in-range free slots.

        Raises:
            ValueError: naming the field and what was expected.
        """
        sc.check_keys("storage", state, (*self._STATE_FIELDS, "free"))
        self._check_dtypes(state)
        rows = sc.check_array("storage.rows", state["rows"], "f", self.rows.shape, finite=True)
        term = rows[:, -1]
        if not np.isin(term, (0.0, 1.0)).all():
            raise ValueError("state entry 'storage.rows' has a terminated column with values other than 0 and 1")
        for name in ("curiosity", "param"):
            arr = sc.check_array(f"storage.{name}", state[name], "f", getattr(self, name).shape)
            if np.isinf(arr).any():
                raise ValueError(f"state entry 'storage.{name}' holds inf (NaN marks a value not given)")
        sc.check_array("storage.task", state["task"], "iu", self.task.shape, lo=0, hi=int(np.iinfo(np.int16).max))
        sc.check_array("storage.step", state["step"], "iu", self.step.shape, lo=0)
        free = sc.check_array("storage.free", state["free"], "iu", (None,), lo=0, hi=self.capacity - 1)
        if len(np.unique(free)) != len(free):
            raise ValueError("state entry 'storage.free' lists a slot twice")

    def _check_dtypes(self, state: dict[str, Any]) -> None:
        """Each array has the dtype this storage writes (:func:`~curiosity_replay.statecheck.check_dtypes`)."""
        expected = {name: getattr(self, name).dtype for name in self._STATE_FIELDS} | {"free": self._FREE_DTYPE}
        sc.check_dtypes("storage", state, expected, writer="the storage", source="Storage.state_dict")

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict`; it is checked whole (:meth:`check_state`) before anything is assigned."""
        self.check_state(state)
        for name in self._STATE_FIELDS:
            getattr(self, name)[...] = state[name]
        self._free = [int(s) for s in state["free"]]
