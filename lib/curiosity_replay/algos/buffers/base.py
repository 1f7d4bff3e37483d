"""The face every replay buffer shares, and the helpers the policies use.

A buffer = one :class:`~curiosity_replay.algos.buffers.storage.Storage` + a policy that decides which slots
survive. Subclasses implement ``_add_row``, ``_sample_slots``, ``part_slots`` and the policy part of the
state; everything users touch (validation, ``add``, ``sample``, ``composition``, ``state_dict``) lives
here so that every buffer behaves the same at its edges (DESIGN.md, "Every buffer has the same face").
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, overload

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.storage import Batch, Row, Storage, Transitions, make_row, make_transitions
from curiosity_replay.validation import check_flag, check_int, fail, is_int

_INT64_MAX = int(np.iinfo(np.int64).max)


def largest_remainder_split(total: int, sizes: np.ndarray) -> np.ndarray:
    """Split ``total`` draws over parts proportionally to ``sizes`` (SPEC §3.3, largest remainder).

    Each part gets floor(total·n_j/n); the leftover draws go one each to the parts with the largest
    fractional parts, ties to the lower index. Integer arithmetic only, so the result is exact.

    Shape:
        sizes: (P,) non-negative ints with a positive sum -> (P,) ints summing to ``total``

    Raises:
        ValueError: ``total`` not an integer >= 0, or ``sizes`` not a 1-d integer array of non-negative sizes
            with a positive sum (SPEC §3.3: parts of total n > 0); the split would not add up to ``total``.
    """
    if not is_int(total) or total < 0:
        fail("total", "an integer >= 0", total, hint="the number of draws to split")
    raw = np.asarray(sizes)
    if raw.ndim != 1 or raw.dtype.kind not in "iu":
        fail("sizes", f"a 1-d array of integers, one part size each (this one has dtype {raw.dtype}, shape "
             f"{raw.shape})", raw.tolist())
    sizes = raw.astype(np.int64, copy=False)
    n = int(sizes.sum())
    # Two reductions only: this runs at every sample, and the split below adds up to total only on this contract.
    if n <= 0 or int(sizes.min()) < 0:
        fail("sizes", "non-negative integers with a positive sum (SPEC §3.3)", raw.tolist(),
             hint="split over parts of which at least one holds rows")
    scaled = total * sizes
    draws = scaled // n
    remainder = scaled % n
    left = total - int(draws.sum())
    if left:
        # Stable sort on -remainder keeps the lower index first among equal remainders.
        order = np.argsort(-remainder, kind="stable")
        draws[order[:left]] += 1
    return draws


@dataclass(frozen=True)
class SampleInfo:
    """Where each row of a batch came from (``sample(n, with_info=True)``), for studies of what was replayed.

    The hidden fields (``task``, ``step``, ``param``) are the ones stored at ``add``; no policy read them to
    draw the batch (SPEC §2 t).

    Shape:
        slot: (B,) int64, the storage slot of each row (a slot is reused once its row is evicted)
        part: (B,) str, the part each row was drawn from (``part_slots``' names, e.g. ``fifo``, ``sub0``)
        task: (B,) int16 ground-truth task id; step: (B,) int64 global env step
        curiosity, param: (B,) as stored, NaN where none was given
    """

    slot: np.ndarray
    part: np.ndarray
    task: np.ndarray
    step: np.ndarray
    curiosity: np.ndarray
    param: np.ndarray

    def __len__(self) -> int:
        return int(self.slot.shape[0])


class ReplayBuffer:
    """Base class of every buffer: validation, the shared face, composition and state.

    Args:
        capacity: the budget N of stored transitions.
        obs_dim: observation size S.
        act_dim: action size A.
        seed: seed of the buffer's own ``numpy.random.Generator`` (keys, coins, batch indices).
        n_slots: storage slots the policy needs (usually ``capacity``).
    """

    kind: ClassVar[str] = "base"
    #: whether ``add`` must be given a finite curiosity >= 0 (the policy reads it; a curiosity is a mean of squared
    #: errors, SPEC §3.5).
    needs_curiosity: ClassVar[bool] = False
    #: whether the buffer places task boundaries (the task-separated buffers); the others report none.
    places_boundaries: ClassVar[bool] = False
    #: the reservoir key of the hybrid buffers ("uniform" or "curiosity"); None for a buffer without a reservoir.
    key_kind: ClassVar[str | None] = None

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int, n_slots: int | None = None) -> None:
        self._capacity = check_int("capacity", capacity, 1)
        self.obs_dim = check_int("obs_dim", obs_dim, 1)
        self.act_dim = check_int("act_dim", act_dim, 1)
        self.seed = check_int("seed", seed, 0)
        self.storage = Storage(self._capacity if n_slots is None else n_slots, self.obs_dim, self.act_dim)
        self.rng = np.random.default_rng(self.seed)
        # Internal arrival counter: the order in which transitions were added. Used as the tie-breaker
        # among equal keys, so no policy needs to read the hidden ``step`` field.
        self.arrival = np.zeros(self.storage.capacity, np.int64)
        self.n_added = 0

    # ----------------------------------------------------------------------------------------- face
    @property
    def capacity(self) -> int:
        """The budget asked for (a policy's rounding may use a few slots less, e.g. MTR)."""
        return self._capacity

    def __len__(self) -> int:
        raise NotImplementedError

    def config(self) -> dict[str, Any]:
        """The construction parameters; ``load_state_dict`` requires them to match."""
        return {"capacity": self._capacity, "obs_dim": self.obs_dim, "act_dim": self.act_dim}

    def add(
        self,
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
    ) -> None:
        """Add one transition (obs shape (S,)) or a batch of k (obs shape (k, S)), in order.

        ``task`` (ground-truth task id) and ``step`` (global env step) are stored for analysis only;
        no policy reads them, except the ``oracle`` buffer, which reads ``task`` (or, given
        ``oracle_boundaries``, ``step``). ``curiosity`` is the
        per-transition curiosity (SPEC §3.5), required by the curiosity-driven buffers.

        Raises:
            ValueError: a field with the wrong shape, dtype or a non-finite value, a missing or negative
                curiosity where the buffer needs one (:attr:`needs_curiosity`), or a boundary that a task-separated
                buffer cannot hold (more sub-reservoirs than its reservoir has rows). Nothing is stored when it
                raises.
        """
        if self.needs_curiosity and curiosity is None:
            raise ValueError(
                f"buffer {self.kind!r} orders or splits its data by curiosity: pass curiosity=<per-transition "
                "value> to add() (buffers that need none: 'fifo', 'hrb', 'mtr', 'oracle')"
            )
        if np.ndim(obs) == 1:  # one transition: the per-env-step hot path
            row = make_row(self.obs_dim, self.act_dim, obs, action, reward, next_obs, terminated, task, step,
                           curiosity, param)
            if self.needs_curiosity and row[1] < 0.0:
                self._refuse_negative_curiosity(row[1])
            self._add_row(row)
            return
        tr = make_transitions(self.obs_dim, self.act_dim, obs, action, reward, next_obs, terminated,
                              task=task, step=step, curiosity=curiosity, param=param)
        if self.needs_curiosity and (tr.curiosity < 0.0).any():
            self._refuse_negative_curiosity(float(tr.curiosity.min()))
        self._add(tr)

    def _refuse_negative_curiosity(self, value: float) -> None:
        # Refused here, at the add that gives it: accepted, it becomes a key that load_state_dict refuses (hcb,
        # hcb_ts), or the log-shift detector raises on it C_f adds later, from an unrelated add (hrbts, hcb_ts).
        raise ValueError(
            f"curiosity must be >= 0 for buffer {self.kind!r}, which orders or splits its data by it; got "
            f"{value!r} (a curiosity is a mean of squared prediction errors, SPEC §3.5; shift or square a signed "
            "score first)"
        )

    def _add(self, tr: Transitions) -> None:
        for i in range(len(tr)):
            self._add_row(tr.row(i))

    def _add_row(self, row: Row) -> None:
        raise NotImplementedError

    def _new_slot(self, row: Row) -> int:
        """Take a free slot, write ``row`` into it and stamp its arrival."""
        slot = self.storage.take_slot()
        self.storage.write(slot, row)
        self.arrival[slot] = self.n_added
        self.n_added += 1
        return slot

    @overload
    def sample(self, batch_size: int, *, with_info: Literal[False] = False) -> Batch: ...

    @overload
    def sample(self, batch_size: int, *, with_info: Literal[True]) -> tuple[Batch, SampleInfo]: ...

    def sample(self, batch_size: int, *, with_info: bool = False) -> Batch | tuple[Batch, SampleInfo]:
        """A batch of exactly ``batch_size`` rows, drawn uniformly with replacement inside each part.

        Args:
            batch_size: rows to draw.
            with_info: also return a :class:`SampleInfo` (slot, part, task id, step ... of every row). The
                rows drawn, and the RNG draws, are the same either way.

        Raises:
            ValueError: ``batch_size`` < 1 or larger than the number of stored transitions, or ``with_info`` not a
                bool.
        """
        if type(with_info) is not bool:  # the per-env-step path: an identity test for the common case
            with_info = check_flag("with_info", with_info)
        batch_size = check_int("batch_size", batch_size, 1)
        if batch_size > len(self):
            raise ValueError(
                f"batch_size {batch_size} is larger than the {len(self)} transitions stored; "
                f"sample at most len(buffer) rows (wait until the buffer holds >= batch_size)"
            )
        slots = self._sample_slots(batch_size)
        batch = self.storage.gather(slots)
        return (batch, self.sample_info(slots)) if with_info else batch

    def sample_info(self, slots: np.ndarray) -> SampleInfo:
        """The :class:`SampleInfo` of the rows at ``slots`` (shape (B,), stored slots, repeats allowed).

        Raises:
            ValueError: slots that are not a 1-d array of integers in [0, storage capacity), or a slot that
                holds no stored transition.
        """
        arr = np.asarray(slots)
        n = self.storage.capacity
        # Refused, not cast: int64 would truncate 1.7 to slot 1, and a negative slot would index from the end.
        if arr.ndim != 1 or (arr.size and arr.dtype.kind not in "iu"):
            raise ValueError(f"slots must be a 1-d array of integer storage slots (e.g. SampleInfo.slot); got dtype "
                             f"{arr.dtype}, shape {arr.shape}")
        slots = arr.astype(np.int64)
        outside = (slots < 0) | (slots >= n)
        if outside.any():
            raise ValueError(f"slots must lie in [0, {n}), the storage slots; "
                             f"got {sorted(set(slots[outside].tolist()))}")
        part = np.full(self.storage.capacity, "", dtype=object)
        for name, held in self.part_slots().items():
            part[held] = name
        names = part[slots]
        if np.any(names == ""):
            raise ValueError(f"slots {sorted(set(slots[names == ''].tolist()))} hold no stored transition")
        st = self.storage
        return SampleInfo(slot=slots.copy(), part=names.astype(str), task=st.task[slots].copy(),
                          step=st.step[slots].copy(), curiosity=st.curiosity[slots].copy(),
                          param=st.param[slots].copy())

    def _sample_slots(self, batch_size: int) -> np.ndarray:
        raise NotImplementedError

    def part_slots(self) -> dict[str, np.ndarray]:
        """Slots of every part, by part name (e.g. ``fifo``, ``reservoir``, ``sub0``, ``residual``)."""
        raise NotImplementedError

    def fifo_parts(self) -> tuple[str, ...]:
        """Names of the parts that ``composition(exclude_fifo=True)`` leaves out (the hybrid front)."""
        return ()

    def composition(self, exclude_fifo: bool = False) -> dict[int, float]:
        """Share of stored transitions per ground-truth task id (paper Figs. 10, 11, 15, 16, 18, 19).

        Args:
            exclude_fifo: leave out the 5 % front FIFO of the hybrid buffers, as the authors' plots do.
                Buffers without a front (``fifo``, ``mtr``) report the whole buffer either way.

        Returns:
            ``{task id: share}`` over the tasks present, shares summing to 1; ``{}`` when empty.
        """
        counts = self.composition_counts(exclude_fifo)
        total = sum(counts.values())
        return {task: count / total for task, count in counts.items()} if total else {}

    def composition_counts(self, exclude_fifo: bool = False) -> dict[int, int]:
        """Number of stored transitions per ground-truth task id (see :meth:`composition`).

        Raises:
            ValueError: ``exclude_fifo`` not a bool (a truthy string would leave the front out).
        """
        skip = set(self.fifo_parts()) if check_flag("exclude_fifo", exclude_fifo) else set()
        parts = [slots for name, slots in self.part_slots().items() if name not in skip]
        slots = np.concatenate(parts) if parts else np.zeros(0, np.int64)
        tasks, counts = np.unique(self.storage.task[slots], return_counts=True)
        return {int(t): int(c) for t, c in zip(tasks, counts)}

    def composition_by_part(self) -> dict[str, dict[int, int]]:
        """Counts per task id inside each part (SPEC §5.1 item 3)."""
        out = {}
        for name, slots in self.part_slots().items():
            tasks, counts = np.unique(self.storage.task[slots], return_counts=True)
            out[name] = {int(t): int(c) for t, c in zip(tasks, counts)}
        return out

    @property
    def boundaries(self) -> list[tuple[int, int, int]]:
        """Placed task boundaries: (offer index, step of the triggering transition, number of sub-reservoirs
        after it). Empty for the buffers that place none (:attr:`places_boundaries` False)."""
        return []

    # ---------------------------------------------------------------------------------------- state
    def state_dict(self) -> dict[str, Any]:
        """Everything needed to continue bit-identically: config, storage, RNG and policy state."""
        return {
            "kind": self.kind,
            "config": self.config(),
            "storage": self.storage.state_dict(),
            "rng": copy.deepcopy(self.rng.bit_generator.state),
            "arrival": self.arrival.copy(),
            "n_added": self.n_added,
            "policy": self._policy_state(),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore a :meth:`state_dict` of a buffer of the same kind and configuration.

        The whole state is checked first (types, shapes, finiteness, ranges, and that every slot is in
        exactly one part or free); only then is anything assigned.

        Raises:
            ValueError: the state comes from another buffer kind or configuration, or is damaged; the
                buffer is untouched.
        """
        if not isinstance(state, dict) or "kind" not in state or "config" not in state:
            raise ValueError("state_dict must be a dict produced by ReplayBuffer.state_dict()")
        if state["kind"] != self.kind:
            raise ValueError(
                f"state_dict is from a {state['kind']!r} buffer but this buffer is {self.kind!r}; "
                f"build the buffer with make_buffer({state['kind']!r}, ...) to load it"
            )
        if state["config"] != self.config():
            saved = state["config"] if isinstance(state["config"], dict) else {}
            diff = {k: (v, self.config().get(k)) for k, v in saved.items() if self.config().get(k) != v}
            raise ValueError(
                f"state_dict configuration differs from this {self.kind!r} buffer's "
                f"(saved, here): {diff}; build the buffer with the saved parameters"
            )
        sc.check_keys("buffer", state, ("storage", "rng", "arrival", "n_added", "policy"))
        self.storage.check_state(state["storage"])
        sc.check_bit_generator_state("rng", state["rng"], type(self.rng.bit_generator).__name__)
        sc.check_dtypes("", state, {"arrival": self.arrival.dtype})
        arrival = sc.check_array("arrival", state["arrival"], "iu", self.arrival.shape, lo=0)
        # n_added is stamped into the int64 arrival array at the next add
        n_added = sc.check_int("n_added", state["n_added"], 0, _INT64_MAX)
        if arrival.size and arrival.max() >= max(n_added, 1):
            raise ValueError(f"state entry 'arrival' holds {arrival.max()}, not below n_added={n_added}")
        occupied = self._check_policy_state(sc.check_keys("policy", state["policy"], ()), n_added)
        if occupied is not None:
            self._check_slots(occupied, np.asarray(state["storage"]["free"]))
        self.storage.load_state_dict(state["storage"])
        self.rng.bit_generator.state = copy.deepcopy(state["rng"])
        self.arrival[...] = arrival
        self.n_added = n_added
        self._load_policy_state(state["policy"])

    def _check_slots(self, occupied: np.ndarray, free: np.ndarray) -> None:
        """Every storage slot is held by exactly one part or is free (else the policy would overwrite live
        rows or lose slots)."""
        every = np.sort(np.concatenate([np.asarray(occupied, np.int64), free.astype(np.int64)]))
        if not np.array_equal(every, np.arange(self.storage.capacity)):
            raise ValueError("state_dict parts and free list do not partition the storage slots "
                             "(a slot is held twice, lost, or out of range)")

    def _check_policy_state(self, state: dict[str, Any], n_added: int) -> np.ndarray | None:
        """Validate the policy part of a state; return the slots it occupies (None: it does not use the
        free list) or raise ValueError."""
        raise NotImplementedError

    def _policy_state(self) -> dict[str, Any]:
        raise NotImplementedError

    def _load_policy_state(self, state: dict[str, Any]) -> None:
        raise NotImplementedError

    def __repr__(self) -> str:
        params = ", ".join(f"{k}={v!r}" for k, v in self.config().items())
        return f"{type(self).__name__}({params}, seed={self.seed}, len={len(self)})"
