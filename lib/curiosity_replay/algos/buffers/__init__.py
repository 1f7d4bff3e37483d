"""Replay buffers for task-agnostic continual RL (paper §2; SPEC §3.1-3.9).

Build one by name with :func:`make_buffer`::

    buf = make_buffer("hrbts", capacity=20_000, obs_dim=3, act_dim=1, seed=0, n=600, k=8000, m=1.5)
    buf.add(obs, action, reward, next_obs, terminated, task=0, step=t, curiosity=c)
    batch = buf.sample(512)        # Batch(obs, action, reward, next_obs, terminated)
    buf.composition(exclude_fifo=True)   # {task id: share}
    batch, info = buf.sample(512, with_info=True)   # info: slot, part, task, step ... of every row
    buf.boundaries                 # placed task boundaries ([] for the buffers that place none)
"""

from __future__ import annotations

from typing import Any

from curiosity_replay.algos.buffers.base import ReplayBuffer, SampleInfo, largest_remainder_split
from curiosity_replay.algos.buffers.fifo import FIFOBuffer
from curiosity_replay.algos.buffers.hybrid import (
    CuriousTaskSeparatedBuffer,
    HybridBuffer,
    HybridCuriousBuffer,
    HybridReservoirBuffer,
    OracleTaskSeparatedBuffer,
    TaskSeparatedBuffer,
)
from curiosity_replay.algos.buffers.mtr import KAPLANIS, MultiTimescaleBuffer
from curiosity_replay.algos.buffers.storage import Batch, Transitions
from curiosity_replay.validation import check_choice, check_flag

#: Every buffer name ``make_buffer`` accepts, in the paper's order, then the variants.
BUFFER_NAMES = ("fifo", "hrb", "mtr", "hrbts", "hcb", "hcb_ts", "oracle")
#: The five buffers the paper compares.
PAPER_BUFFERS = ("fifo", "hrb", "mtr", "hrbts", "hcb")
#: The buffers that read a per-transition curiosity (``needs_curiosity``); a run computes curiosity for every
#: transition and trains the ensemble for them (SPEC §3.6).
CURIOSITY_BUFFERS = ("hrbts", "hcb", "hcb_ts")
MTR_VARIANTS = {"default": {"n_sub": 3, "beta": 0.5}, "kaplanis": KAPLANIS}


def make_buffer(
    name: str,
    capacity: int,
    obs_dim: int,
    act_dim: int,
    seed: int,
    *,
    fifo_frac: float = 0.05,
    n_sub: int | None = None,
    beta: float | None = None,
    n: int | None = None,
    k: int | None = None,
    m: float | None = None,
    no_waste: bool = True,
    mtr_variant: str = "default",
    oracle_boundaries: list[int] | None = None,
    record_trace: bool = False,
    max_subreservoirs: int | None = None,
    detector_kind: str = "snr",
    arl: float | None = None,
    task_similarity: bool = False,
) -> ReplayBuffer:
    """Build the buffer called ``name`` (one of :data:`BUFFER_NAMES`).

    Args:
        name: ``fifo``, ``hrb``, ``mtr``, ``hrbts``, ``hcb``, ``hcb_ts`` or ``oracle``.
        capacity: total budget N (front + long-term part for the hybrids).
        obs_dim, act_dim: transition sizes S and A.
        seed: seed of the buffer's own numpy Generator.
        fifo_frac: front fraction of the hybrids, of the capacity and of each batch (paper §3.4: 0.05).
        n_sub, beta: MTR sub-buffers and promotion probability (default 3 and 0.5; SPEC §2 o).
        n, k, m: SNR detector window, quiet-count threshold and factor (hrbts, hcb_ts; paper Table 2).
        no_waste: MTR overflow store on (the authors' default).
        mtr_variant: ``default`` (3, 0.5) or ``kaplanis`` (20, 0.85); explicit n_sub / beta win.
        oracle_boundaries: ``oracle`` only: force boundaries at these step indices (strictly increasing)
            instead of the true task changes, one per listed step, at the first offered row whose ``step``
            reaches it. Steps that one offered row reaches together open one boundary, and steps that the
            first offered row reaches open none (no row before them to separate), so
            ``schedule.change_points``, which start at 0, may be passed whole.
        record_trace: hrbts / hcb_ts: keep the detector's per-offer trace (Fig. 2).
        max_subreservoirs: hrbts / hcb_ts / oracle: cap on the number of sub-reservoirs (SPEC §2 y).
        detector_kind: hrbts / hcb_ts: ``snr`` (the paper's rule, n, k, m) or ``logshift`` (the scale-free
            rule of :mod:`curiosity_replay.algos.shift_detector`, whose one setting is ``arl``).
        arl: ``logshift`` only: the nominal in-control average run length in offers (None: its default).
        task_similarity: hrbts / hcb_ts, beyond the paper: a task that comes back returns to its old
            sub-reservoir (paper §5.1's second open problem; :mod:`curiosity_replay.algos.task_similarity`).

    Parameters a buffer does not use are ignored (the flags no_waste, record_trace and task_similarity must still
    be bools, for every buffer), so one parameter set can build every buffer; that is why
    every one after ``seed`` is keyword-only (``make_buffer("mtr", N, S, A, 0, 20)`` would have set the
    ``fifo_frac`` that MTR ignores, not ``n_sub``).

    Raises:
        ValueError: unknown name or an invalid parameter, with the allowed values.
    """
    check_choice("buffer name", name, BUFFER_NAMES)
    # A truthy non-bool (record_trace=1, "no") would have been taken as True, silently.
    no_waste, record_trace, task_similarity = (check_flag(flag, value) for flag, value in (
        ("no_waste", no_waste), ("record_trace", record_trace), ("task_similarity", task_similarity)))
    if name == "fifo":
        return FIFOBuffer(capacity, obs_dim, act_dim, seed)
    if name == "mtr":
        preset: dict[str, Any] = MTR_VARIANTS[check_choice("mtr_variant", mtr_variant, MTR_VARIANTS)]
        return MultiTimescaleBuffer(capacity, obs_dim, act_dim, seed,
                                    n_sub=preset["n_sub"] if n_sub is None else n_sub,
                                    beta=preset["beta"] if beta is None else beta, no_waste=no_waste)
    if name == "hrb":
        return HybridReservoirBuffer(capacity, obs_dim, act_dim, seed, fifo_frac)
    if name == "hcb":
        return HybridCuriousBuffer(capacity, obs_dim, act_dim, seed, fifo_frac)
    if name == "oracle":
        return OracleTaskSeparatedBuffer(capacity, obs_dim, act_dim, seed, fifo_frac,
                                         oracle_boundaries=oracle_boundaries, max_subreservoirs=max_subreservoirs)
    cls = TaskSeparatedBuffer if name == "hrbts" else CuriousTaskSeparatedBuffer
    return cls(capacity, obs_dim, act_dim, seed, fifo_frac, n=n, k=k, m=m, record_trace=record_trace,
               max_subreservoirs=max_subreservoirs, detector_kind=detector_kind, arl=arl,
               task_similarity=task_similarity)


__all__ = [
    "BUFFER_NAMES",
    "CURIOSITY_BUFFERS",
    "PAPER_BUFFERS",
    "Batch",
    "CuriousTaskSeparatedBuffer",
    "FIFOBuffer",
    "HybridBuffer",
    "HybridCuriousBuffer",
    "HybridReservoirBuffer",
    "MultiTimescaleBuffer",
    "OracleTaskSeparatedBuffer",
    "ReplayBuffer",
    "SampleInfo",
    "TaskSeparatedBuffer",
    "Transitions",
    "largest_remainder_split",
    "make_buffer",
]
