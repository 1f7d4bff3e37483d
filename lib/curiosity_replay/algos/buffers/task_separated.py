"""Task-separated reservoir: the long-term part of HRBTS, hcb_ts and the oracle (SPEC §3.8, paper §2.2.2).

Sub-reservoirs R_1..R_T are keyed min-heaps over slots of the buffer's one storage; only the newest,
R_T, receives data. At a boundary, T grows, cap = C_r // T, and every older sub-reservoir hands
exactly its lowest-(key, arrival) surplus over cap into the residual pool P (nothing is lost; paper
Fig. 3). P stays sampleable and gives up its oldest item on every accepted insert into R_T. T never exceeds C_r:
a boundary that could open R_{C_r + 1} (cap 0, every later row dropped) raises ValueError, its offer undone.

Boundaries come from a :class:`BoundarySource`: the curiosity-SNR detector (HRBTS, hcb_ts), the true
task changes (the ``oracle`` buffer, the only policy that reads the hidden ``task`` field), or a fixed
list of step indices (``oracle_boundaries``, a test and ablation hook).

Beyond the paper, ``similarity`` (a :class:`~curiosity_replay.algos.task_similarity.ProbeState`; the
buffers' ``task_similarity`` option) sends a task that comes back to the sub-reservoir it had before
(paper §5.1, the second open problem). A boundary does not change the reservoir at once: the next L offers
form a *probe*, held in L spare storage slots of their own (the part ``probe``, sampled like the others),
while R_1..R_T and P stay as they are. The decision then settles it. A new task: the paper's boundary (R_{T+1},
cap = C_r // (T + 1), the surplus into P), and the probe's rows are inserted into R_{T+1} in their order with
the keys drawn when they were offered, as the paper's rule would have inserted them. A held task R_j: the
probe's rows are inserted into R_j by the same rule, T and cap stay, and R_j receives the data from then on.
With ``similarity`` an accepted insert frees the oldest residual item only when the receiver grows (a
replacement frees what it replaces) and while the long-term part holds C_r, so the long-term total never
falls: it holds min(C_r, offers placed) outside the probe. The sub-reservoirs' side samples, the
test's data, see every offer (:mod:`~curiosity_replay.algos.task_similarity`, point 7).

The boundary log gets its row when the boundary is found, with the count T of sub-reservoirs holding data and
target -1 (:attr:`TaskSeparatedReservoir.boundary_targets`); the decision sets the count after it (T + 1 or T)
and the target. A run that ends inside a probe therefore records the count without the probe and target -1
for its last boundary, the probe's rows in the part ``probe``. A boundary found during a probe first decides
that probe on the rows it has. At ``max_subreservoirs`` a boundary still starts a probe, decided among the
held sub-reservoirs only: a held task R_j takes it back, otherwise the data stay where the paper's rule at
the limit puts them, in the active sub-reservoir (its boundary is logged with target = that one).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.base import largest_remainder_split
from curiosity_replay.algos.buffers.reservoir import KeyPolicy, SlotHeap, _check_keys_kind
from curiosity_replay.algos.buffers.storage import Storage
from curiosity_replay.algos.detector import SNRDetector
from curiosity_replay.algos.shift_detector import LogShiftDetector
from curiosity_replay.algos.task_similarity import ProbeState
from curiosity_replay.validation import check_int


class BoundarySource:
    """Decides, for each offered slot, whether a new task starts with it."""

    def is_boundary(self, slot: int) -> bool:
        raise NotImplementedError

    def state_dict(self) -> dict[str, Any]:
        return {}

    def check_state(self, path: str, state: Any) -> None:
        """Raise ValueError unless ``state`` is a valid :meth:`state_dict` of this source."""
        sc.check_keys(path, state, ())

    def load_state_dict(self, state: dict[str, Any]) -> None:
        pass


class DetectorBoundaries(BoundarySource):
    """A detector (the SNR rule or the log-shift rule) fed with the offered transition's curiosity (SPEC §2 e:
    a lag of C_f steps)."""

    def __init__(self, storage: Storage, detector: SNRDetector | LogShiftDetector) -> None:
        self.storage = storage
        self.detector = detector

    def is_boundary(self, slot: int) -> bool:
        return self.detector.update(float(self.storage.curiosity[slot]))

    def state_dict(self) -> dict[str, Any]:
        return {"detector": self.detector.state_dict()}

    def check_state(self, path: str, state: Any) -> None:
        self.detector.check_state(sc.check_keys(path, state, ("detector",))["detector"])

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.detector.load_state_dict(state["detector"])


class TaskChangeBoundaries(BoundarySource):
    """Oracle: a boundary whenever the offered transition's true task differs from the previous one's."""

    def __init__(self, storage: Storage) -> None:
        self.storage = storage
        self.last_task = -1

    def is_boundary(self, slot: int) -> bool:
        task = int(self.storage.task[slot])
        fire = self.last_task >= 0 and task != self.last_task
        self.last_task = task
        return fire

    def state_dict(self) -> dict[str, Any]:
        return {"last_task": self.last_task}

    def check_state(self, path: str, state: Any) -> None:
        sc.check_int(f"{path}.last_task", sc.check_keys(path, state, ("last_task",))["last_task"], -1,
                     int(np.iinfo(np.int16).max))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.last_task = int(state["last_task"])


class StepBoundaries(BoundarySource):
    """Forced boundaries at listed steps (SPEC §3.8 hook): each listed step opens one sub-reservoir, at the
    first offered transition whose ``step`` reaches it.

    Once per listed step, not once per row: a batched ``add`` of k envs offers k rows of one step, and a
    boundary per row would open k - 1 sub-reservoirs of one row each. Listed steps that one offered row
    passes together open one boundary, and those the first offered row reaches open none
    (:meth:`TaskSeparatedReservoir._is_boundary`).

    Args:
        steps: strictly increasing step indices (the oracle buffer checks them).
    """

    def __init__(self, storage: Storage, steps: list[int]) -> None:
        self.storage = storage
        self.steps = [int(s) for s in steps]
        #: listed steps consumed so far (a prefix of ``steps``)
        self.n_fired = 0

    def is_boundary(self, slot: int) -> bool:
        step, passed = int(self.storage.step[slot]), self.n_fired
        while self.n_fired < len(self.steps) and self.steps[self.n_fired] <= step:
            self.n_fired += 1
        return self.n_fired > passed

    def state_dict(self) -> dict[str, Any]:
        return {"n_fired": self.n_fired}

    def check_state(self, path: str, state: Any) -> None:
        sc.check_int(f"{path}.n_fired", sc.check_keys(path, state, ("n_fired",))["n_fired"], 0, len(self.steps))

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.n_fired = int(state["n_fired"])


class TaskSeparatedReservoir:
    """Sub-reservoirs split at detected boundaries plus a residual pool (SPEC §3.8).

    Args:
        capacity: C_r, the long-term budget shared by all sub-reservoirs and the residual.
        key: uniform keys (HRBTS, oracle) or curiosity keys (hcb_ts).
        boundaries: what opens a new sub-reservoir.
        storage: the buffer's storage (its ``step`` field is read only to log boundaries and the offered
            steps of the trace).
        arrival: the buffer's arrival stamp per slot (tie-breaker and residual order).
        free: hands a slot that left back to the storage.
        n_slots: size of the buffer's storage (for the shared slot -> member position map).
        max_subreservoirs: boundaries found once this many sub-reservoirs exist are ignored (the
            detector still runs and logs them; SPEC §2 y); with ``similarity`` such a boundary still probes,
            deciding among the held sub-reservoirs only. None: unbounded.
        similarity: return a recurring task to its old sub-reservoir (module docstring); None: the
            paper's rule, a new sub-reservoir at every boundary.
    """

    def __init__(self, capacity: int, key: KeyPolicy, boundaries: BoundarySource, storage: Storage,
                 arrival: np.ndarray, free: Callable[[int], None], n_slots: int,
                 max_subreservoirs: int | None = None, similarity: ProbeState | None = None) -> None:
        if max_subreservoirs is not None:
            check_int("max_subreservoirs", max_subreservoirs, 1)
        self.max_subreservoirs = max_subreservoirs
        self.capacity = capacity
        self.storage = storage
        self.key = key
        self.boundaries = boundaries
        self.arrival = arrival
        self.free = free
        self.position = np.zeros(n_slots, np.int64)
        self.subs: list[SlotHeap] = [SlotHeap(capacity, self.position)]
        #: the sub-reservoir that receives data: always the newest without ``similarity``
        self.active = 0
        self.similarity = similarity
        self.cap = capacity
        self.residual = np.zeros(0, np.int64)  # slots ordered by arrival, oldest first
        self.residual_head = 0
        self.n_offered = 0
        #: one row per boundary: (offer index, step of the triggering transition, new T)
        self.boundary_log: list[tuple[int, int, int]] = []
        #: the ``step`` of every offered transition, kept only when a trace is recorded (Fig. 2's x axis)
        self.offered_steps: list[int] | None = None

    @property
    def residual_size(self) -> int:
        return len(self.residual) - self.residual_head

    @property
    def long_size(self) -> int:
        """Rows held by the sub-reservoirs and the residual (a running probe's rows not counted)."""
        return sum(h.size for h in self.subs) + self.residual_size

    @property
    def size(self) -> int:
        return sum(h.size for h in self.subs) + self.residual_size + (self.similarity.n if self.similarity else 0)

    def offer(self, slot: int) -> bool:
        """Offer the transition in ``slot`` (it just left the front FIFO); return whether it was kept (with
        ``similarity``, a probe row counts as kept until the probe's decision places it).

        Raises:
            ValueError: ``slot`` is a boundary that could open more sub-reservoirs than C_r rows can hold; nothing
                changed (:meth:`_is_boundary`).
        """
        probe = self.similarity
        found = self._is_boundary(slot)
        if self.offered_steps is not None:
            self.offered_steps.append(int(self.storage.step[slot]))
        if probe is None:
            if found and not self.at_limit:
                self._boundary(slot)
            return self._insert(slot)
        if found and probe.active:
            self._decide()  # a new boundary ends the running probe on the rows it has, before the limit is read
        if found:  # at the limit too: the probe may still return a recurring task to its old sub-reservoir
            self.boundary_log.append((self.n_offered, int(self.storage.step[slot]), len(self.subs)))
            probe.start()
        if not probe.active:
            st = self.storage
            probe.observe(self.active, st.obs[slot], st.action[slot], st.next_obs[slot], int(self.arrival[slot]))
            return self._insert(slot)
        self.n_offered += 1
        st = self.storage
        if probe.record(st.obs[slot], st.action[slot], st.next_obs[slot], self.key(slot), slot,
                        int(self.arrival[slot])):
            self._decide()
        return True

    def _is_boundary(self, slot: int) -> bool:
        """Whether a new task starts with ``slot`` (the boundary source's verdict).

        A boundary at the first offer is none: no row precedes it to separate, and it would leave R_1 empty
        for good, holding C_r // T of the budget (``oracle_boundaries`` from ``schedule.change_points``, which
        start at 0). The detectors cannot fire there (the SNR rule tests from its n-th value on, the log-shift
        rule after its warm-up), nor the task changes (the first task is no change).

        Raises:
            ValueError: the boundary could open more sub-reservoirs than C_r rows can hold; the source is
                restored first, so the offer changed nothing.
        """
        if not self.may_overflow(1):
            return self.boundaries.is_boundary(slot) and self.n_offered > 0
        # The source changes as it decides, and a refused offer must leave it as it was: its state (with a
        # recorded trace, the trace too) is copied, only near the edge, where the next boundary could leave cap 0.
        saved = self.boundaries.state_dict()
        if not self.boundaries.is_boundary(slot) or self.n_offered == 0:
            return False
        self.boundaries.load_state_dict(saved)
        n = self._most_subs(1)
        raise ValueError(
            f"the long-term reservoir of {self.capacity} rows cannot hold {n} sub-reservoirs (C_r // {n} = 0 rows "
            f"each: every later row would be dropped); the boundary found at step {int(self.storage.step[slot])} "
            f"would open sub-reservoir {n}. Use a larger buffer (capacity), a larger detector k (fewer detected "
            f"boundaries), fewer boundaries (task changes, oracle_boundaries) or max_subreservoirs <= {self.capacity}"
        )

    def may_overflow(self, n_boundaries: int) -> bool:
        """Whether ``n_boundaries`` more boundaries could open more sub-reservoirs than C_r rows can hold."""
        return self._most_subs(n_boundaries) > self.capacity

    def _most_subs(self, n_boundaries: int) -> int:
        """The most sub-reservoirs that ``n_boundaries`` more boundaries can leave: one each, one more for the
        decision of a running probe (``similarity``), none beyond ``max_subreservoirs``."""
        n = len(self.subs) + n_boundaries + int(self.similarity is not None and self.similarity.active)
        return n if self.max_subreservoirs is None else min(n, self.max_subreservoirs)

    @property
    def at_limit(self) -> bool:
        """Whether ``max_subreservoirs`` sub-reservoirs exist (a boundary then opens none)."""
        return self.max_subreservoirs is not None and len(self.subs) >= self.max_subreservoirs

    def _insert(self, slot: int) -> bool:
        """Offer ``slot`` to the active sub-reservoir (SPEC §3.8 ``offer``, after the detector)."""
        self.n_offered += 1
        return self._place(slot, self.key(slot), int(self.arrival[slot]))

    def _place(self, slot: int, key: float, arrival: int) -> bool:
        """Put ``slot`` into the active sub-reservoir by its rule: grow below cap, else replace the minimum
        when ``key`` is larger. The paper's rule frees the oldest residual item on every accepted insert;
        with ``similarity`` only on a growth while the long-term part holds C_r (a replacement frees the item
        it replaces; below C_r there is room), so that the total never falls and reaches C_r."""
        target = self.subs[self.active]
        grow = target.size < self.cap
        full = self.similarity is None or (grow and self.long_size >= self.capacity)
        # Strict: equal keys are rejected. cap is 0 only in a state saved with more sub-reservoirs than C_r slots
        # (by a version that did not refuse such boundaries).
        if not grow and (self.cap == 0 or not key > target.min_key()):
            self.free(slot)
            return False
        if self.residual_size and full:
            self.free(int(self.residual[self.residual_head]))
            self.residual_head += 1
        if grow:
            target.push(key, arrival, slot)
        else:
            self.free(target.replace_min(key, arrival, slot))
        return True

    def _boundary(self, slot: int | None) -> None:
        """Open R_{T+1}: each older sub-reservoir moves its lowest-priority surplus into the residual (and
        log the boundary of ``slot``; None: it is logged already, the decision of a probe)."""
        n_subs = len(self.subs) + 1
        self.cap = self.capacity // n_subs
        moved = [self.residual[self.residual_head:]]
        for heap in self.subs:
            surplus = max(0, heap.size - self.cap)
            moved.append(np.array([heap.pop_min() for _ in range(surplus)], np.int64))
        pool = np.concatenate(moved)
        self.residual = pool[np.argsort(self.arrival[pool], kind="stable")]
        self.residual_head = 0
        self.subs.append(SlotHeap(max(self.cap, 1), self.position))
        self.active = len(self.subs) - 1
        if slot is not None:
            self.boundary_log.append((self.n_offered, int(self.storage.step[slot]), n_subs))

    def _decide(self) -> None:
        """Decide the running probe: a new task gets R_{T+1} by the paper's rule at a boundary, a held task
        R_j; then the probe's rows are placed into it in their order, each by the receiver's rule. At
        ``max_subreservoirs`` the decision is among the held sub-reservoirs only: a held task R_j, else the
        paper's rule at the limit (the boundary is ignored, the active sub-reservoir keeps receiving)."""
        probe = self.similarity
        assert probe is not None and probe.active
        match = probe.decide()
        if match.target is not None:
            self.active = match.target
        elif not self.at_limit:
            self._boundary(None)
        for key, arrival, slot in probe.finish(self.active):
            self._place(slot, key, arrival)
        offer, step, _ = self.boundary_log[-1]
        self.boundary_log[-1] = (offer, step, len(self.subs))

    @property
    def boundary_targets(self) -> list[int] | None:
        """Per logged boundary, the sub-reservoir its data went to, -1 while its probe runs (None without
        ``similarity``)."""
        return None if self.similarity is None else list(self.similarity.targets)

    def part_sizes(self) -> np.ndarray:
        """Sizes of [R_1, ..., R_T, P], and of the running probe's rows with ``similarity``."""
        probe = [] if self.similarity is None else [self.similarity.n]
        return np.array([h.size for h in self.subs] + [self.residual_size] + probe, np.int64)

    def sample(self, k: int, rng: np.random.Generator) -> np.ndarray:
        """Split ``k`` over [R_1, ..., R_T, P(, probe)] by largest remainder on sizes; uniform inside each."""
        draws = largest_remainder_split(k, self.part_sizes())
        t = len(self.subs)
        out = []
        for heap, d in zip(self.subs, draws[:t]):
            if d:
                out.append(heap.sample(int(d), rng))
        if draws[t]:
            out.append(self.residual[self.residual_head + rng.integers(0, self.residual_size, int(draws[t]))])
        if self.similarity is not None and draws[t + 1]:
            out.append(self.similarity.slots[rng.integers(0, self.similarity.n, int(draws[t + 1]))])
        return np.concatenate(out)

    def part_slots(self) -> dict[str, np.ndarray]:
        """Slots of ``sub<j>``, ``residual`` and, with ``similarity``, ``probe`` (the running probe's rows)."""
        parts = {f"sub{j}": h.occupied() for j, h in enumerate(self.subs)}
        parts["residual"] = self.residual[self.residual_head:].copy()
        if self.similarity is not None:
            parts["probe"] = self.similarity.probe_slots()
        return parts

    def state_dict(self) -> dict[str, Any]:
        state = {
            "subs": [h.state_dict() for h in self.subs],
            "cap": self.cap,
            "residual": self.residual[self.residual_head:].copy(),
            "n_offered": self.n_offered,
            "boundary_log": np.asarray(self.boundary_log, np.int64).reshape(-1, 3),
            "boundaries": self.boundaries.state_dict(),
            "offered_steps": None if self.offered_steps is None else np.asarray(self.offered_steps, np.int64),
        }
        if self.similarity is not None:  # without it the state is the paper rule's, key for key
            state["active"] = self.active
            state["similarity"] = self.similarity.state_dict()
        return state

    def check_state(self, path: str, state: Any) -> np.ndarray:
        """Validate a :meth:`state_dict` whole; return the slots held by the sub-reservoirs and the residual.

        Raises:
            ValueError: naming the entry.
        """
        keys: tuple[str, ...] = ("subs", "cap", "residual", "n_offered", "boundary_log", "boundaries", "offered_steps")
        if self.similarity is not None:
            keys = (*keys, "active", "similarity")
        sc.check_keys(path, state, keys)
        sc.check_dtypes(path, state, dict.fromkeys(("residual", "boundary_log", "offered_steps"), np.dtype(np.int64)))
        subs = state["subs"]
        if not isinstance(subs, list) or not subs:
            raise ValueError(f"state entry '{path}.subs' must be a non-empty list of sub-reservoir states")
        if self.max_subreservoirs is not None and len(subs) > self.max_subreservoirs:
            raise ValueError(f"state entry '{path}.subs' holds {len(subs)} sub-reservoirs, more than "
                             f"max_subreservoirs={self.max_subreservoirs}")
        n = len(self.position)
        held = []
        for i, heap in enumerate(subs):
            held.append(SlotHeap.check_state(f"{path}.subs[{i}]", heap, n, self.capacity))
            _check_keys_kind(f"{path}.subs[{i}].keys", heap["keys"], self.key.kind)
        cap = sc.check_int(f"{path}.cap", state["cap"], 0, self.capacity)
        if cap != self.capacity // len(subs):
            raise ValueError(f"state entry '{path}.cap'={cap} does not equal C_r // T = {self.capacity // len(subs)}")
        held.append(sc.check_array(f"{path}.residual", state["residual"], "iu", (None,), lo=0, hi=n - 1))
        offered = sc.check_int(f"{path}.n_offered", state["n_offered"], 0)
        probe_slots = self._check_log(path, state, len(subs))
        if probe_slots is not None:
            held.append(probe_slots)
            _check_keys_kind(f"{path}.similarity.keys", state["similarity"]["keys"], self.key.kind)
        self.boundaries.check_state(f"{path}.boundaries", state["boundaries"])
        steps = state["offered_steps"]
        if (steps is None) != (self.offered_steps is None):
            raise ValueError(f"state entry '{path}.offered_steps' is {'absent' if steps is None else 'present'}, "
                             f"but this buffer {'records' if steps is None else 'does not record'} a trace")
        if steps is not None:
            sc.check_array(f"{path}.offered_steps", steps, "iu", (offered,), lo=0)
        return np.concatenate(held)

    def _check_log(self, path: str, state: dict[str, Any], n_subs: int) -> np.ndarray | None:
        """The boundary log has a row per boundary: exactly T − 1 under the paper's rule, at least T − 1 with
        ``similarity`` (a boundary that returns to a held task adds none); the probe state matches it.
        Return the running probe's slots (None without ``similarity``)."""
        if self.similarity is None:
            sc.check_array(f"{path}.boundary_log", state["boundary_log"], "iu", (n_subs - 1, 3), lo=0)
            return None
        log = sc.check_array(f"{path}.boundary_log", state["boundary_log"], "iu", (None, 3), lo=0)
        if len(log) < n_subs - 1:
            raise ValueError(f"state entry '{path}.boundary_log' has {len(log)} rows, fewer than T - 1 = {n_subs - 1}")
        if len(log) and log[-1, 2] != n_subs:
            raise ValueError(f"state entry '{path}.boundary_log' ends with {log[-1, 2]} sub-reservoirs; "
                             f"{n_subs} hold data")
        active = sc.check_int(f"{path}.active", state["active"], 0, n_subs - 1)
        slots = self.similarity.check_state(f"{path}.similarity", state["similarity"], len(log), n_subs,
                                            len(self.position))
        decided = [int(t) for t in state["similarity"]["targets"] if t >= 0]
        if active != (decided[-1] if decided else 0):
            raise ValueError(f"state entry '{path}.active'={active} is not the last decided target "
                             f"({decided[-1] if decided else 0})")
        return slots

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.subs = [SlotHeap.from_state(h, self.position) for h in state["subs"]]
        self.active = len(self.subs) - 1
        if self.similarity is not None:
            self.active = int(state["active"])
            self.similarity.load_state_dict(state["similarity"])
        self.cap = int(state["cap"])
        self.residual = np.asarray(state["residual"], np.int64).copy()
        self.residual_head = 0
        self.n_offered = int(state["n_offered"])
        self.boundary_log = [tuple(int(v) for v in row) for row in state["boundary_log"]]  # type: ignore[misc]
        self.boundaries.load_state_dict(state["boundaries"])
        steps = state["offered_steps"]
        self.offered_steps = None if steps is None else [int(v) for v in steps]
