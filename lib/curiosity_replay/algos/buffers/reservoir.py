"""Keyed reservoir: a min-heap of (key, arrival, slot) over slots of the buffer's storage (SPEC §3.2).

Key ~ U(0, 1), drawn once per offer, makes it a uniform reservoir sample of everything ever offered
(random-key reservoir sampling; HRB, HRBTS). Key = the transition's stored curiosity makes it keep the
most curious transitions ever offered (HCB, hcb_ts). Keys are fixed at insertion.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.storage import Storage

KEY_KINDS = ("uniform", "curiosity")


class SlotHeap:
    """Min-heap of ``(key, arrival, slot)`` plus a dense member array for O(1) uniform sampling.

    The heap decides who leaves (lowest key; among equal keys the earliest arrival); ``members``
    lists the same slots densely so that sampling is one ``rng.integers`` and one gather.
    ``position`` (shared by all heaps of one buffer) maps a slot to its index in ``members``.

    Shape:
        members: (max_size,) int64, the first ``size`` entries are occupied
    """

    #: dtype of each array of :meth:`state_dict` (:meth:`check_state` refuses any other).
    STATE_DTYPES = {"keys": np.dtype(np.float64), "arrivals": np.dtype(np.int64), "slots": np.dtype(np.int64),
                    "members": np.dtype(np.int64)}

    def __init__(self, max_size: int, position: np.ndarray) -> None:
        self.max_size = max_size
        self.heap: list[tuple[float, int, int]] = []
        self.members = np.zeros(max_size, np.int64)
        self.position = position

    @property
    def size(self) -> int:
        return len(self.heap)

    def min_key(self) -> float:
        return self.heap[0][0]

    def push(self, key: float, arrival: int, slot: int) -> None:
        heapq.heappush(self.heap, (key, arrival, slot))
        self.members[len(self.heap) - 1] = slot
        self.position[slot] = len(self.heap) - 1

    def replace_min(self, key: float, arrival: int, slot: int) -> int:
        """Put ``slot`` in place of the minimum; return the slot that left."""
        _, _, old = heapq.heapreplace(self.heap, (key, arrival, slot))
        where = self.position[old]
        self.members[where] = slot
        self.position[slot] = where
        return old

    def pop_min(self) -> int:
        """Remove the minimum (key, arrival) entry; return its slot."""
        _, _, old = heapq.heappop(self.heap)
        where = self.position[old]
        last = self.members[len(self.heap)]  # the old last member (size already shrank by one)
        self.members[where] = last
        self.position[last] = where
        return old

    def sample(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Shape: (k,) slots drawn uniformly with replacement."""
        return self.members[rng.integers(0, len(self.heap), k)]

    def occupied(self) -> np.ndarray:
        return self.members[: len(self.heap)].copy()

    def state_dict(self) -> dict[str, Any]:
        keys, arrivals, slots = (zip(*self.heap) if self.heap else ((), (), ()))
        return {
            "max_size": self.max_size,
            "keys": np.asarray(keys, self.STATE_DTYPES["keys"]),
            "arrivals": np.asarray(arrivals, self.STATE_DTYPES["arrivals"]),
            "slots": np.asarray(slots, self.STATE_DTYPES["slots"]),
            "members": self.occupied(),
        }

    @staticmethod
    def check_state(path: str, state: Any, n_slots: int, max_size: int | None = None) -> np.ndarray:
        """Validate a :meth:`state_dict`: equal-length keys / arrivals / slots in heap order (no NaN key),
        members the same slots, at most ``max_size`` entries, every array of the dtype :meth:`state_dict` writes
        (:data:`STATE_DTYPES`: a float128 key would overflow to an inf float64 key, a uint64 arrival beyond
        int64 wrap); return the occupied slots.

        Raises:
            ValueError: naming the entry.
        """
        sc.check_keys(path, state, ("max_size", "keys", "arrivals", "slots", "members"))
        sc.check_dtypes(path, state, SlotHeap.STATE_DTYPES)
        cap = sc.check_int(f"{path}.max_size", state["max_size"], 1, None if max_size is None else max_size)
        keys = sc.check_array(f"{path}.keys", state["keys"], "f", (None,), finite=True)
        size = len(keys)
        arrivals = sc.check_array(f"{path}.arrivals", state["arrivals"], "iu", (size,), lo=0)
        slots = sc.check_array(f"{path}.slots", state["slots"], "iu", (size,), lo=0, hi=n_slots - 1)
        members = sc.check_array(f"{path}.members", state["members"], "iu", (size,), lo=0, hi=n_slots - 1)
        if size > cap:
            raise ValueError(f"state entry {path!r} holds {size} entries, more than its max_size {cap}")
        if not np.array_equal(np.sort(slots), np.sort(members)) or len(np.unique(slots)) != size:
            raise ValueError(f"state entry {path!r}: members and heap slots differ or repeat a slot")
        child = np.arange(1, size)
        parent = (child - 1) // 2
        ordered = (keys[parent] < keys[child]) | ((keys[parent] == keys[child]) & (arrivals[parent] <= arrivals[child]))
        if not ordered.all():
            raise ValueError(f"state entry {path!r} is not in min-heap order of (key, arrival)")
        return np.asarray(members)

    @classmethod
    def from_state(cls, state: dict[str, Any], position: np.ndarray) -> SlotHeap:
        heap = cls(int(state["max_size"]), position)
        heap.heap = [(float(k), int(a), int(s)) for k, a, s in zip(state["keys"], state["arrivals"], state["slots"])]
        members = np.asarray(state["members"], np.int64)
        heap.members[: len(members)] = members
        position[members] = np.arange(len(members))
        return heap


def _check_keys_kind(path: str, keys: np.ndarray, kind: str) -> None:
    """Uniform keys are draws of U(0, 1); curiosity keys are curiosities (>= 0, SPEC §3.5)."""
    if keys.size and (keys.min() < 0.0 or (kind == "uniform" and keys.max() >= 1.0)):
        raise ValueError(f"state entry {path!r} holds keys outside the range of {kind} keys "
                         f"({'[0, 1)' if kind == 'uniform' else '>= 0'})")


class KeyPolicy:
    """Where an offered slot's key comes from: a fresh U(0, 1) draw or its stored curiosity."""

    def __init__(self, kind: str, storage: Storage, rng: np.random.Generator) -> None:
        if kind not in KEY_KINDS:
            raise ValueError(f"key must be one of {KEY_KINDS}; got {kind!r}")
        self.kind = kind
        self.storage = storage
        self.rng = rng

    def __call__(self, slot: int) -> float:
        if self.kind == "uniform":
            return float(self.rng.random())
        return float(self.storage.curiosity[slot])


class KeyedReservoir:
    """Long-term part of HRB / HCB: one keyed reservoir of ``capacity`` slots (SPEC §3.2).

    ``offer`` either grows the reservoir, replaces its minimum when the new key is strictly larger,
    or rejects; every slot that leaves is handed back through ``free``.
    """

    def __init__(self, capacity: int, key: KeyPolicy, arrival: np.ndarray,
                 free: Callable[[int], None], n_slots: int) -> None:
        self.capacity = capacity
        self.key = key
        self.arrival = arrival
        self.free = free
        self.heap = SlotHeap(capacity, np.zeros(n_slots, np.int64))

    @property
    def size(self) -> int:
        return self.heap.size

    def offer(self, slot: int) -> bool:
        """Offer the transition in ``slot``; return whether it was kept."""
        key = self.key(slot)
        heap = self.heap
        if heap.size < self.capacity:
            heap.push(key, int(self.arrival[slot]), slot)
            return True
        if key > heap.min_key():  # strict: equal keys are rejected
            self.free(heap.replace_min(key, int(self.arrival[slot]), slot))
            return True
        self.free(slot)
        return False

    def sample(self, k: int, rng: np.random.Generator) -> np.ndarray:
        return self.heap.sample(k, rng)

    def part_slots(self) -> dict[str, np.ndarray]:
        return {"reservoir": self.heap.occupied()}

    def state_dict(self) -> dict[str, Any]:
        return {"heap": self.heap.state_dict()}

    def check_state(self, path: str, state: Any) -> np.ndarray:
        """Validate a :meth:`state_dict` (uniform keys in [0, 1)); return the occupied slots."""
        heap = sc.check_keys(path, state, ("heap",))["heap"]
        slots = SlotHeap.check_state(f"{path}.heap", heap, len(self.heap.position), self.capacity)
        if int(heap["max_size"]) != self.capacity:
            raise ValueError(f"state entry '{path}.heap.max_size' is {heap['max_size']}; this reservoir holds "
                             f"{self.capacity}")
        _check_keys_kind(f"{path}.heap.keys", heap["keys"], self.key.kind)
        return slots

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.heap = SlotHeap.from_state(state["heap"], self.heap.position)
