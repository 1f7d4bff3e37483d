"""Where the runs of a results folder stand: the heartbeat a training run writes and the ``status`` command.

A paper-length run trains for hours, and a sweep's own bar only moves when a whole run ends. So while it
trains, every run writes ``<run dir>/progress.json`` (:class:`Heartbeat`): its label, the env step it has
reached out of ``total_steps``, its recent speed (over the last :data:`RATE_WINDOW_S` seconds, or since
this process started or resumed it when that is shorter), the last step it
checkpointed, and the process and host that train it. The file is replaced atomically, at most every
:data:`HEARTBEAT_S` seconds and at each checkpoint, so a reader never sees a torn file. It is output only:
it changes no number of the run and is never read by the runner.

:func:`folder_status` reads a results folder and sorts every run into one of four states:

* ``finished``: ``run.json`` is there (the run is stored; a sweep skips it);
* ``training``: a live process on this host holds the run's lock (or one on another host, which cannot
  be checked from here);
* ``interrupted``: no live process holds it, and its checkpoint is there: the same ``run``/``sweep`` command
  resumes it from the checkpointed step;
* ``not resumable``: no live process and no checkpoint (it stopped before its first checkpoint, or ran
  without ``--checkpoint-every``): the same command starts it again from step 0.

Runs started by a version without the heartbeat have no label; their step is the last one in ``live.csv``.
"""

from __future__ import annotations

import contextlib
import json
import os
import platform
import re
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from curiosity_replay.algos.buffers import BUFFER_NAMES
from curiosity_replay.experiments.livelog import CSV_NAME
from curiosity_replay.experiments.results import ResultsStore, StoredRun, atomic_write_bytes

__all__ = ["HEARTBEAT_S", "PROGRESS_NAME", "RATE_WINDOW_S", "Heartbeat", "RunStatus", "folder_status", "format_status",
           "training_note"]

PROGRESS_NAME = "progress.json"
#: Seconds between two heartbeats of a training run (a checkpoint writes one at once).
HEARTBEAT_S = 30.0
#: Seconds of recent training the recorded speed covers. The speed since the start would be optimistic for a
#: long time: the warm-up steps before SAC's first update are several times faster than the rest.
RATE_WINDOW_S = 600.0
#: A training run whose heartbeat is older than this many seconds is flagged as possibly stuck.
SILENT_S = 10 * HEARTBEAT_S
#: A run id (:func:`curiosity_replay.experiments.results.run_id`): 16 hex digits.
RUN_ID = re.compile(r"[0-9a-f]{16}")


class Heartbeat:
    """Writes a training run's ``progress.json`` (see the module docstring); never raises on a write error.

    Args:
        path: the file (the runner uses ``<run dir>/progress.json``).
        run_id, label: the run (``RunSpec.label()``, e.g. ``pendulum/prolonged/hrbts/seed1/paper``).
        total_steps: env steps of the whole run (T).
        step: the step this process starts at (0, or the checkpoint's step when it resumes).
        resumed: whether ``step`` is a checkpoint's step.
        clock: wall clock in seconds (``time.time``; tests pass their own).
    """

    def __init__(self, path: str | os.PathLike[str], run_id: str, label: str, total_steps: int, step: int,
                 resumed: bool, clock: Callable[[], float] = time.time) -> None:
        self.path = Path(path)
        self.clock = clock
        self.started, self.start_step = clock(), int(step)
        self.record: dict[str, Any] = {
            "run_id": run_id, "label": label, "total_steps": int(total_steps), "step": int(step),
            "steps_per_s": None, "checkpoint_step": int(step) if resumed else None,
            "pid": os.getpid(), "host": platform.node(), "started": self.started, "updated": self.started,
        }
        self._last_write = -float("inf")
        #: (time, step) at each write; the oldest is the anchor of the speed (see :meth:`_rate`).
        self._samples: deque[tuple[float, int]] = deque([(self.started, self.start_step)])
        self.beat(step, force=True)

    def beat(self, step: int, *, checkpoint: bool = False, force: bool = False) -> None:
        """Record ``step``; write the file if :data:`HEARTBEAT_S` passed since the last write, at a
        checkpoint (``checkpoint=True``: ``step`` is now the step a resume starts from) or when forced."""
        now = self.clock()
        if checkpoint:
            self.record["checkpoint_step"] = int(step)
        if not (checkpoint or force or now - self._last_write >= HEARTBEAT_S):
            return
        self.record.update(step=int(step), steps_per_s=self._rate(now, int(step)), updated=now)
        # A full disk or a vanished folder must not kill hours of training over a progress note.
        with contextlib.suppress(OSError):
            atomic_write_bytes(self.path, json.dumps(self.record, indent=1).encode())
            self._last_write = now

    def _rate(self, now: float, step: int) -> float | None:
        """Steps per second since the youngest sample at least :data:`RATE_WINDOW_S` old (since the start
        while none is); ``None`` before any step or second has passed. Records ``(now, step)``."""
        while len(self._samples) > 1 and now - self._samples[1][0] >= RATE_WINDOW_S:
            self._samples.popleft()
        then, then_step = self._samples[0]
        self._samples.append((now, step))
        return (step - then_step) / (now - then) if now > then and step > then_step else None


@dataclass(frozen=True)
class RunStatus:
    """One unfinished run of a results folder (see the module docstring for ``state``)."""

    run_id: str
    state: str
    label: str | None = None
    step: int | None = None
    total_steps: int | None = None
    steps_per_s: float | None = None
    checkpoint_step: int | None = None
    detail: str = ""

    @property
    def eta_s(self) -> float | None:
        """Seconds left at the recorded speed (``None`` unless training with a known speed and length)."""
        if self.state != "training" or not self.steps_per_s or self.total_steps is None or self.step is None:
            return None
        return max(self.total_steps - self.step, 0) / self.steps_per_s


def read_progress(path: Path) -> dict[str, Any]:
    """The heartbeat record at ``path``; ``{}`` when it is missing or not a JSON object (read as data only)."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def last_live_step(path: Path, tail_bytes: int = 4096) -> int | None:
    """The step of the last complete row of a ``live.csv`` (``None`` when there is none)."""
    try:
        with open(path, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(f.tell() - tail_bytes, 0))
            lines = f.read().decode("utf-8", "replace").splitlines()
    except OSError:
        return None
    for line in reversed(lines[1:] if len(lines) > 1 else lines):
        head = line.split(",", 1)[0]
        if head.isdigit():
            return int(head)
    return None


def _int(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) else None


def _float(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def run_status(store: ResultsStore, rid: str, clock: Callable[[], float] = time.time) -> RunStatus:
    """The state of the unfinished run ``rid`` of ``store``, from its lock, checkpoint and heartbeat."""
    beat = read_progress(store.run_dir(rid) / PROGRESS_NAME)
    label = beat.get("label") if isinstance(beat.get("label"), str) else None
    step = _int(beat.get("step"))
    if step is None:
        step = last_live_step(store.run_dir(rid) / CSV_NAME)
    fields: dict[str, Any] = dict(label=label, step=step, total_steps=_int(beat.get("total_steps")),
                                   checkpoint_step=_int(beat.get("checkpoint_step")))
    has_checkpoint = store.checkpoint_file(rid).is_file()
    holder = store.lock(rid).live_holder()
    if holder is not None:
        where = f"pid {holder.get('pid')} on {holder.get('host')}" if holder else "its lock is being written"
        if holder and holder.get("host") != platform.node():
            where += " (another host: not checked from here)"
        updated = _float(beat.get("updated"))
        silent = None if updated is None else clock() - updated
        if silent is not None and silent > SILENT_S:
            where += f"; no heartbeat for {silent / 60:.0f} min"
        return RunStatus(rid, "training", steps_per_s=_float(beat.get("steps_per_s")), detail=where, **fields)
    if has_checkpoint:
        at = fields["checkpoint_step"]
        return RunStatus(rid, "interrupted", detail=f"the same command resumes it from "
                                                    f"{f'step {at:,}' if at is not None else 'its checkpoint'}",
                         **fields)
    return RunStatus(rid, "not resumable", detail="no checkpoint: the same command starts it again from step 0",
                     **fields)


def check_results_folder(root: str | os.PathLike[str]) -> None:
    """Raise ``FileNotFoundError`` unless ``root`` is an existing results folder; the message tells a path
    that does not exist from one that is a file (a command that reads a folder must not report success on
    either)."""
    root = Path(root)
    if not root.exists():
        raise FileNotFoundError(f"results folder {root} does not exist; pass the --results folder the runs were "
                                "started with")
    if not root.is_dir():
        raise FileNotFoundError(f"results folder {root} exists but is not a directory; pass the --results folder "
                                "the runs were started with")


def folder_status(root: str | os.PathLike[str],
                  clock: Callable[[], float] = time.time) -> tuple[list[StoredRun], list[RunStatus]]:
    """The finished runs of the results folder ``root`` and the state of each unfinished one.

    An unfinished run is a run folder without ``run.json``, or a checkpoint or lock in ``.checkpoints``;
    folders whose name is not a run id (16 hex digits) are not runs.

    Raises:
        FileNotFoundError: ``root`` is not a directory.
        CorruptResultsError: a ``run.json`` is unreadable or describes another run.
    """
    store = ResultsStore(root)
    check_results_folder(store.root)
    finished = store.runs()
    done = {r.run_id for r in finished}
    names = {p.name for p in store.root.iterdir() if p.is_dir()}
    checkpoints = store.root / ".checkpoints"
    if checkpoints.is_dir():
        names |= {p.name.removesuffix(".lock") for p in checkpoints.iterdir() if p.is_dir() or p.suffix == ".lock"}
    candidates = {n for n in names if RUN_ID.fullmatch(n)}  # not a TensorBoard folder or the like
    unfinished = [run_status(store, rid, clock) for rid in sorted(candidates - done)]
    return finished, unfinished


def training_note(store: ResultsStore, rid: str, name: str) -> str | None:
    """``"hrbts/seed1 57% 23 steps/s, 33 min left"`` for a run a live process trains (``None`` otherwise):
    the sweep bar's note on its runs in flight."""
    s = run_status(store, rid)
    if s.state != "training" or s.step is None:
        return None
    text = f"{name} {100 * s.step / s.total_steps:.0f}%" if s.total_steps else f"{name} step {s.step:,}"
    if s.steps_per_s:
        text += f" {s.steps_per_s:.0f} steps/s"
    if s.eta_s is not None:
        text += f", {_duration(s.eta_s)} left"
    return text


def _buffer_rank(buffer: str) -> tuple[int, str]:
    """Sort key: the library's buffer order (:data:`BUFFER_NAMES`, the paper's five first), unknown ones last."""
    return (BUFFER_NAMES.index(buffer) if buffer in BUFFER_NAMES else len(BUFFER_NAMES), buffer)


def _duration(seconds: float) -> str:
    minutes = round(seconds / 60)
    return f"{minutes} min" if minutes < 120 else f"{minutes / 60:.1f} h"


def format_status(root: str | os.PathLike[str], finished: list[StoredRun], unfinished: list[RunStatus]) -> str:
    """The ``status`` command's text: finished runs counted per (env, setting, profile) and buffer, then
    one line per unfinished run (step, speed, time left, state)."""
    lines = [f"{root}: {len(finished)} finished, {len(unfinished)} unfinished"]
    groups: dict[str, dict[str, int]] = {}
    for run in finished:
        m = run.meta
        per = groups.setdefault(f"{m.get('env')}/{m.get('setting')}/{m.get('profile')}", {})
        per[str(m.get("buffer"))] = per.get(str(m.get("buffer")), 0) + 1
    for group, per in sorted(groups.items()):
        counts = ", ".join(f"{b} {n}" for b, n in sorted(per.items(), key=lambda item: _buffer_rank(item[0])))
        lines.append(f"  finished {group}: {counts} (runs per buffer)")
    for s in unfinished:
        where = "step ?" if s.step is None else f"step {s.step:,}"
        if s.step is not None and s.total_steps:
            where += f"/{s.total_steps:,} ({100 * s.step / s.total_steps:.0f}%)"
        speed = f", {s.steps_per_s:.1f} steps/s" if s.steps_per_s else ""
        eta = f", about {_duration(s.eta_s)} left" if s.eta_s is not None else ""
        lines.append(f"  {s.run_id} {s.label or '(label unknown: no heartbeat)'}: {where}{speed}{eta}; "
                     f"{s.state}: {s.detail}")
    return "\n".join(lines)
