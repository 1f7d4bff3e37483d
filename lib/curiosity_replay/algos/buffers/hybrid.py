"""The hybrid flow-through front (SPEC §3.3, §2 p) and the four buffers built on it.

Every transition enters a FIFO front of C_f = N·fifo_frac slots; the front's eviction is offered to
the long-term part of C_r = N − C_f slots. A batch takes B·fifo_frac rows from the front and the rest
from the long-term part; while the long-term part holds fewer than its share, the front fills the gap.

- HRB   (``hrb``):    long-term part = uniform-key reservoir (paper §1.1)
- HCB   (``hcb``):    long-term part = curiosity-key reservoir, no detector (paper §2.3; SPEC §3.9)
- HRBTS (``hrbts``):  task-separated uniform reservoir split by the SNR detector (paper §2.2)
- hcb_ts:             task-separated curiosity reservoir split by the detector (the authors' "HCB"; SPEC §2 a)
- oracle:             HRBTS whose boundaries are the true task changes
"""

from __future__ import annotations

from fractions import Fraction
from typing import Any, ClassVar

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.base import ReplayBuffer
from curiosity_replay.algos.buffers.fifo import SlotRing
from curiosity_replay.algos.buffers.reservoir import KeyedReservoir, KeyPolicy
from curiosity_replay.algos.buffers.storage import Row, Transitions
from curiosity_replay.algos.buffers.task_separated import (
    BoundarySource,
    DetectorBoundaries,
    StepBoundaries,
    TaskChangeBoundaries,
    TaskSeparatedReservoir,
)
from curiosity_replay.algos.detector import SNRDetector
from curiosity_replay.algos.shift_detector import BLOCK, DEFAULT_ARL, RUN, WARMUP, LogShiftDetector
from curiosity_replay.algos.task_similarity import ProbeState
from curiosity_replay.validation import (
    check_bool,
    check_choice,
    check_flag,
    check_int,
    check_real,
    check_sequence,
    fail,
    is_int,
)


def fifo_fraction(fifo_frac: Any) -> Fraction:
    """``fifo_frac`` as an exact fraction in (0, 1), so that 0.05·20 000 is exactly 1 000 (SPEC §3.0)."""
    frac = check_real("fifo_frac", fifo_frac, 0.0, 1.0, low_open=True, high_open=True, hint="paper: 0.05")
    return Fraction(frac).limit_denominator(1_000_000)  # float() of an accepted value is exact: the same fraction


class HybridBuffer(ReplayBuffer):
    """A C_f FIFO front flowing into a long-term part; see the module docstring for the variants."""

    kind = "hybrid"

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int, fifo_frac: float = 0.05) -> None:
        self.fifo_frac = fifo_frac
        frac = fifo_fraction(fifo_frac)
        capacity = check_int("capacity", capacity, 1)
        self.front_capacity = capacity * frac.numerator // frac.denominator
        self.long_capacity = capacity - self.front_capacity
        if self.front_capacity < 1 or self.long_capacity < 1:
            raise ValueError(
                f"capacity {capacity} with fifo_frac={fifo_frac} leaves a front of {self.front_capacity} and a "
                f"long-term part of {self.long_capacity} slots; both need >= 1 (raise capacity)"
            )
        self._frac = frac
        super().__init__(capacity, obs_dim, act_dim, seed, n_slots=capacity + self._spare_slots())
        self.front = SlotRing(self.front_capacity)
        self.long = self._make_long_part()

    def _make_long_part(self) -> KeyedReservoir | TaskSeparatedReservoir:
        raise NotImplementedError

    def _spare_slots(self) -> int:
        """Storage slots beyond the budget N that the long-term part may hold for a while (0: none)."""
        return 0

    def config(self) -> dict[str, Any]:
        return {**super().config(), "fifo_frac": self.fifo_frac}

    def __len__(self) -> int:
        return self.front.size + self.long.size

    def _add_row(self, row: Row) -> None:
        if self.front.size == self.front_capacity:
            # Offered before it leaves the front: an offer that raises leaves the front whole. The long-term part
            # frees whatever leaves, so a slot is always free for the new row.
            self.long.offer(self.front.oldest())
            self.front.pop_oldest()
        self.front.push(self._new_slot(row))

    def _sample_slots(self, batch_size: int) -> np.ndarray:
        from_front = batch_size * self._frac.numerator // self._frac.denominator
        from_long = min(batch_size - from_front, self.long.size)
        from_front = batch_size - from_long
        front = self.front.sample(from_front, self.rng)
        if not from_long:
            return front
        return np.concatenate([front, self.long.sample(from_long, self.rng)])

    def fifo_parts(self) -> tuple[str, ...]:
        return ("fifo",)

    def part_slots(self) -> dict[str, np.ndarray]:
        return {"fifo": self.front.ordered(), **self.long.part_slots()}

    def _policy_state(self) -> dict[str, Any]:
        return {"front": self.front.state_dict(), "long": self.long.state_dict()}

    def _check_policy_state(self, state: dict[str, Any], n_added: int) -> np.ndarray:
        sc.check_keys("policy", state, ("front", "long"))
        front = self.front.check_state("policy.front", state["front"], self.storage.capacity)
        return np.concatenate([front, self.long.check_state("policy.long", state["long"])])

    def _load_policy_state(self, state: dict[str, Any]) -> None:
        self.front.load_state_dict(state["front"])
        self.long.load_state_dict(state["long"])


class HybridReservoirBuffer(HybridBuffer):
    """HRB: front + uniform-key reservoir, i.e. a uniform sample of everything that left the front."""

    kind = "hrb"
    key_kind = "uniform"

    def _make_long_part(self) -> KeyedReservoir:
        return KeyedReservoir(self.long_capacity, KeyPolicy(self.key_kind, self.storage, self.rng),
                              self.arrival, self.storage.free_slot, self.storage.capacity)


class HybridCuriousBuffer(HybridReservoirBuffer):
    """HCB (paper version): front + reservoir keeping the C_r most curious transitions offered."""

    kind = "hcb"
    key_kind = "curiosity"
    needs_curiosity = True


class TaskSeparatedBuffer(HybridBuffer):
    """HRBTS: front + task-separated uniform reservoir split at SNR-detected boundaries.

    Args:
        n, k, m: the detector's window, quiet-count threshold and SNR factor (paper Table 2).
        record_trace: keep the detector's per-offer trace (paper Fig. 2).
        detector_kind: ``snr`` (the paper's rule, the default) or ``logshift``
            (:class:`~curiosity_replay.algos.shift_detector.LogShiftDetector`; n, k, m are then unused).
        arl: the log-shift rule's nominal in-control average run length in offers (None: its default).
        max_subreservoirs: ignore boundaries once this many sub-reservoirs exist (SPEC §2 y; default:
            unbounded, as the paper and the authors' code).
        task_similarity: beyond the paper (the second open problem of paper §5.1): a task that comes back returns to
            its old sub-reservoir instead of opening another (:mod:`curiosity_replay.algos.task_similarity`;
            the probe's rows wait in probe_length() spare storage slots until its decision). Off by default:
            the paper's rule, bit for bit.
    """

    kind = "hrbts"
    key_kind = "uniform"
    needs_curiosity = True
    places_boundaries: ClassVar[bool] = True

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int, fifo_frac: float = 0.05, *,
                 n: int | None = None, k: int | None = None, m: float | None = None,
                 record_trace: bool = False, max_subreservoirs: int | None = None, detector_kind: str = "snr",
                 arl: float | None = None, task_similarity: bool = False) -> None:
        check_choice("detector_kind", detector_kind, ("snr", "logshift"))
        self.task_similarity = check_bool("task_similarity", task_similarity)
        record_trace = check_flag("record_trace", record_trace)
        self.detector: SNRDetector | LogShiftDetector
        if detector_kind == "logshift":
            self.detector = LogShiftDetector(DEFAULT_ARL if arl is None else arl, record_trace=record_trace)
        else:
            if arl is not None and arl != DEFAULT_ARL:
                raise ValueError(f"arl={arl!r} sets the log-shift rule; pass detector_kind='logshift' or drop arl")
            if n is None or k is None or m is None:
                raise ValueError(
                    f"buffer {self.kind!r} needs the detector parameters n, k and m (paper Table 2, e.g. "
                    f"Pendulum n=600, k=8000, m=1.5); got n={n!r}, k={k!r}, m={m!r}"
                )
            self.detector = SNRDetector(n, k, m, record_trace=record_trace)
        self.max_subreservoirs = max_subreservoirs
        super().__init__(capacity, obs_dim, act_dim, seed, fifo_frac)

    def config(self) -> dict[str, Any]:
        d = self.detector
        # Optional entries appear only when set, so the config stays as earlier checkpoints recorded it.
        extra = {"task_similarity": True} if self.task_similarity else {}
        if isinstance(d, LogShiftDetector):
            return {**super().config(), "detector_kind": "logshift", "arl": d.arl,
                    "max_subreservoirs": self.max_subreservoirs, **extra}
        return {**super().config(), "n": d.n, "k": d.k, "m": d.m, "max_subreservoirs": self.max_subreservoirs,
                **extra}

    def probe_length(self) -> int:
        """Offers a task-similarity probe gathers after a boundary: the SNR rule's window n, at most k + 1 (the
        rule cannot fire again sooner); the log-shift rule's (WARMUP + RUN)·BLOCK, its shortest spacing of
        boundaries (:mod:`curiosity_replay.algos.task_similarity`, point 6)."""
        d = self.detector
        if isinstance(d, LogShiftDetector):
            return (WARMUP + RUN) * BLOCK
        return min(d.n, d.k + 1)

    def latency_window(self) -> int:
        """W, the offers before a boundary whose side rows a task-similarity test leaves out (they may be the
        new task's, detected late): the SNR rule's window n; the log-shift rule's probe length
        (:mod:`curiosity_replay.algos.task_similarity`, point 8)."""
        d = self.detector
        return self.probe_length() if isinstance(d, LogShiftDetector) else int(d.n)

    def _boundary_source(self) -> BoundarySource:
        return DetectorBoundaries(self.storage, self.detector)

    def _add(self, tr: Transitions) -> None:
        if not self.long.may_overflow(len(tr)):  # type: ignore[union-attr]
            super()._add(tr)
            return
        # Near the edge (len(tr) boundaries could open sub-reservoir C_r + 1) a row of the batch may raise
        # (TaskSeparatedReservoir._is_boundary): the state from before the batch comes back, so none of it is kept.
        saved = self.state_dict()
        try:
            super()._add(tr)
        except ValueError:
            self.load_state_dict(saved)
            raise

    def _make_long_part(self) -> TaskSeparatedReservoir:
        long = TaskSeparatedReservoir(self.long_capacity, KeyPolicy(self.key_kind, self.storage, self.rng),
                                      self._boundary_source(), self.storage, self.arrival,
                                      self.storage.free_slot, self.storage.capacity,
                                      max_subreservoirs=self.max_subreservoirs,
                                      similarity=self._similarity())
        if self.detector is not None and self.detector.record_trace:
            long.offered_steps = []
        return long

    def _similarity(self) -> ProbeState | None:
        if not getattr(self, "task_similarity", False):  # the oracle has no such option
            return None
        return ProbeState(self.probe_length(), self.obs_dim, self.act_dim, self.seed, latency=self.latency_window())

    def _spare_slots(self) -> int:
        """With ``task_similarity``, a probe's rows wait in slots of their own until its decision: the storage
        has probe_length() slots beyond N, and the buffer holds up to N + probe_length() rows meanwhile."""
        return self.probe_length() if getattr(self, "task_similarity", False) else 0

    def detector_trace(self) -> dict[str, np.ndarray]:
        """The detector's per-offer trace (paper Fig. 2; SPEC §5.1 item 4) with the offered transition's
        ``step`` and the env time at which the buffer acts on it (``step`` + C_f, SPEC §2 e).

        Raises:
            ValueError: the buffer was built without ``record_trace=True``.
        """
        if self.detector is None:
            raise ValueError(f"buffer {self.kind!r} places its boundaries without a detector; it has no trace")
        if not self.detector.record_trace:
            raise ValueError(f"buffer {self.kind!r} was built with record_trace=False; pass record_trace=True")
        trace = self.detector.trace()
        steps = np.asarray(self.long.offered_steps, np.int64)  # type: ignore[union-attr]
        return {**trace, "step": steps, "env_time": steps + self.front_capacity}

    @property
    def boundaries(self) -> list[tuple[int, int, int]]:
        """(offer index, step of the triggering transition, number of sub-reservoirs after it; with
        ``task_similarity``, after its probe's decision, or holding data now while the probe runs)."""
        return list(self.long.boundary_log)  # type: ignore[union-attr]

    @property
    def boundary_targets(self) -> list[int] | None:
        """With ``task_similarity``: per boundary, the index of the sub-reservoir (``sub<j>``) that its data
        went to, an older one when the task came back, -1 for a boundary whose probe still runs (a run that
        ends inside a probe; its rows are the part ``probe``); None without it."""
        return self.long.boundary_targets  # type: ignore[union-attr]


class CuriousTaskSeparatedBuffer(TaskSeparatedBuffer):
    """hcb_ts: the authors' "HCB" preset, the task-separated reservoir keyed by curiosity (SPEC §2 a)."""

    kind = "hcb_ts"
    key_kind = "curiosity"


def _forced_steps(oracle_boundaries: Any) -> list[int]:
    """``oracle_boundaries`` as a list of ints: step indices >= 0, strictly increasing (one boundary each)."""
    what = "a list of step indices >= 0"
    steps = check_sequence("oracle_boundaries", oracle_boundaries, hint=what)
    if not all(is_int(s) and s >= 0 for s in steps):
        fail("oracle_boundaries", what, oracle_boundaries)
    out = [int(s) for s in steps]
    if any(b <= a for a, b in zip(out, out[1:])):
        # Refused, not sorted: a repeated step cannot open the one boundary per listed step that it reads as.
        fix = "drop the repeated steps" if len(set(out)) < len(out) else "sort them"
        fail("oracle_boundaries", "strictly increasing step indices, one boundary each", oracle_boundaries,
             hint=f"{fix}, e.g. sorted(set(steps))")
    return out


class OracleTaskSeparatedBuffer(TaskSeparatedBuffer):
    """oracle: HRBTS told the true task changes (or forced ``oracle_boundaries`` step indices).

    The only buffer that reads the hidden ``task`` field (or ``step``, with ``oracle_boundaries``) for a
    decision; it needs no curiosity and runs no detector.
    """

    kind = "oracle"
    needs_curiosity = False

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int, fifo_frac: float = 0.05, *,
                 oracle_boundaries: list[int] | None = None, max_subreservoirs: int | None = None) -> None:
        self.oracle_boundaries = None if oracle_boundaries is None else _forced_steps(oracle_boundaries)
        self.detector = None  # type: ignore[assignment]
        self.max_subreservoirs = max_subreservoirs
        HybridBuffer.__init__(self, capacity, obs_dim, act_dim, seed, fifo_frac)

    def config(self) -> dict[str, Any]:
        return {**HybridBuffer.config(self), "oracle_boundaries": self.oracle_boundaries,
                "max_subreservoirs": self.max_subreservoirs}

    def _boundary_source(self) -> BoundarySource:
        if self.oracle_boundaries is None:
            return TaskChangeBoundaries(self.storage)
        return StepBoundaries(self.storage, self.oracle_boundaries)
