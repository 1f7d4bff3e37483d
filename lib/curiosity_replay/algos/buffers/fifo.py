"""FIFO ring: the baseline buffer and the ring of slots that fronts, MTR and the residual reuse.

SPEC §3.1: O(1) push, O(B) sample. The baseline ``FIFOBuffer`` writes rows at ring positions directly
(slot = position), so a batch of adds is a single vectorised write.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.base import ReplayBuffer
from curiosity_replay.algos.buffers.storage import Row, Transitions


class SlotRing:
    """A FIFO of slot indices with a fixed capacity (oldest at ``head``).

    Shape:
        slots: (capacity,) int64 ring; the occupied positions are head, head+1, ... (mod capacity)
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = capacity
        self.slots = np.zeros(capacity, np.int64)
        self.head = 0
        self.size = 0

    def push(self, slot: int) -> int:
        """Append ``slot`` as the newest; return the evicted oldest slot, or -1 if there was room."""
        if self.size == self.capacity:
            evicted = int(self.slots[self.head])
            self.slots[self.head] = slot
            self.head = (self.head + 1) % self.capacity
            return evicted
        self.slots[(self.head + self.size) % self.capacity] = slot
        self.size += 1
        return -1

    def oldest(self) -> int:
        return int(self.slots[self.head])

    def pop_oldest(self) -> int:
        slot = self.oldest()
        self.head = (self.head + 1) % self.capacity
        self.size -= 1
        return slot

    def sample(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """``k`` slots uniformly with replacement. Shape: (k,)"""
        offsets = rng.integers(0, self.size, k)
        if self.size < self.capacity:
            offsets = (offsets + self.head) % self.capacity
        return self.slots[offsets]

    def ordered(self) -> np.ndarray:
        """Occupied slots, oldest first. Shape: (size,)"""
        return self.slots[(self.head + np.arange(self.size)) % self.capacity]

    def state_dict(self) -> dict[str, Any]:
        return {"slots": self.slots.copy(), "head": self.head, "size": self.size}

    def check_state(self, path: str, state: Any, n_slots: int) -> np.ndarray:
        """Validate a :meth:`state_dict` (int64 slots in [0, n_slots), head < capacity, size <= capacity); return
        the occupied slots.

        Raises:
            ValueError: naming the entry.
        """
        sc.check_keys(path, state, ("slots", "head", "size"))
        sc.check_dtypes(path, state, {"slots": self.slots.dtype})
        slots = sc.check_array(f"{path}.slots", state["slots"], "iu", (self.capacity,), lo=0, hi=n_slots - 1)
        head = sc.check_int(f"{path}.head", state["head"], 0, self.capacity - 1)
        size = sc.check_int(f"{path}.size", state["size"], 0, self.capacity)
        return slots[(head + np.arange(size)) % self.capacity]

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.slots[...] = state["slots"]
        self.head = int(state["head"])
        self.size = int(state["size"])


class FIFOBuffer(ReplayBuffer):
    """The FIFO baseline (``buffer="fifo"``): keeps exactly the last ``capacity`` transitions.

    Sampling draws ``batch_size`` rows uniformly with replacement (SPEC §3.1).
    """

    kind = "fifo"

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int) -> None:
        super().__init__(capacity, obs_dim, act_dim, seed)
        self._pos = 0  # next row to write
        self._size = 0

    def __len__(self) -> int:
        return self._size

    def _add_row(self, row: Row) -> None:
        self.storage.write(self._pos, row)
        self.arrival[self._pos] = self.n_added
        self._pos = (self._pos + 1) % self._capacity
        self._size = min(self._size + 1, self._capacity)
        self.n_added += 1

    def _add(self, tr: Transitions) -> None:
        k, cap = len(tr), self._capacity
        # Only the last `cap` rows of a long batch survive; write them where sequential adds would.
        first = max(0, k - cap)
        rows = np.arange(first, k)
        positions = (self._pos + rows) % cap
        kept = Transitions(**{name: getattr(tr, name)[first:] for name in tr.__dataclass_fields__})
        self.storage.write_many(positions, kept)
        self.arrival[positions] = self.n_added + rows
        self._pos = (self._pos + k) % cap
        self._size = min(self._size + k, cap)
        self.n_added += k

    def _sample_slots(self, batch_size: int) -> np.ndarray:
        # While filling, rows 0..size-1 are the occupied ones; once full, all rows are.
        return self.rng.integers(0, self._size, batch_size)

    def part_slots(self) -> dict[str, np.ndarray]:
        if self._size < self._capacity:
            return {"fifo": np.arange(self._size)}
        return {"fifo": (self._pos + np.arange(self._capacity)) % self._capacity}

    def _policy_state(self) -> dict[str, Any]:
        return {"pos": self._pos, "size": self._size}

    def _check_policy_state(self, state: dict[str, Any], n_added: int) -> None:
        # Rows are written at ring positions directly, so pos and size follow from n_added alone.
        sc.check_keys("policy", state, ("pos", "size"))
        pos = sc.check_int("policy.pos", state["pos"], 0, self._capacity - 1)
        size = sc.check_int("policy.size", state["size"], 0, self._capacity)
        if (pos, size) != (n_added % self._capacity, min(n_added, self._capacity)):
            raise ValueError(f"state entries policy.pos={pos}, policy.size={size} do not match n_added={n_added} "
                             f"(expected {n_added % self._capacity}, {min(n_added, self._capacity)})")

    def _load_policy_state(self, state: dict[str, Any]) -> None:
        self._pos = int(state["pos"])
        self._size = int(state["size"])
