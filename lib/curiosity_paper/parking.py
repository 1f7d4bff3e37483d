"""Parked checkpoints: an unfinished campaign run kept where it outlives its machine.

A campaign's results folder goes with the machine that is handed back, and a run longer than one working
session (Walker2d: about 7 CPU hours) would then start over every time. ``python -m curiosity_paper
campaign --park`` copies the checkpoint of every unfinished run into the parked folder (``--parked DIR``,
default ``paper/parked/``; keep it on storage outside the clone, since checkpoints of 7-28 MB do not belong
in git) as ``<run id>.pt`` with a sidecar ``<run id>.json`` (step, size, sha256, CPU, time). The next
campaign given that folder finds a run that its results folder does not hold but that is parked, copies
the checkpoint back (checked against its sha256) and resumes it. Where both folders hold a checkpoint of a
run, the one further along wins: the campaign resumes from it, and parking never replaces a parked
checkpoint with one at an earlier step (:class:`BehindParkedError`). Shipping the run removes its parked files.

A checkpoint holds tensors and plain data only (:mod:`curiosity_replay.experiments.checkpoint`) and is
read without executing anything. The resumed steps are bit-identical to an uninterrupted run on the same
CPU; on another CPU model a matrix product may round differently, and the run's ``provenance.segments``
record which CPU trained which steps.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from curiosity_replay import paths
from curiosity_replay.experiments import checkpoint as ckpt
from curiosity_replay.experiments.results import ResultsStore, atomic_write_bytes, cpu_model
from curiosity_replay.experiments.runner import RunLogs

#: The keys of a parked run's sidecar ``<run id>.json``.
SIDECAR_KEYS = ("run_id", "step", "bytes", "sha256", "cpu", "parked_at")


class BehindParkedError(ValueError):
    """The parked checkpoint of a run is further along than the one offered to :func:`park`: nothing is parked."""


def parked_dir() -> Path:
    """``paper/parked/`` of the paper directory in use (:func:`curiosity_replay.paths.paper_dir`)."""
    return paths.paper_dir() / "parked"


def _folder(parked: str | os.PathLike[str] | None) -> Path:
    return Path(parked) if parked is not None else parked_dir()


@dataclass(frozen=True)
class ParkedRun:
    """A parked checkpoint: run ``run_id`` at env step ``step``, ``bytes`` long with digest ``sha256``."""

    run_id: str
    step: int
    bytes: int
    sha256: str
    cpu: str
    parked_at: str

    def checkpoint(self, parked: Path) -> Path:
        return parked / f"{self.run_id}.pt"


def _sidecar(parked: Path, rid: str) -> Path:
    return parked / f"{rid}.json"


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def find(rid: str, parked: str | os.PathLike[str] | None = None) -> ParkedRun | None:
    """Run ``rid``'s parked checkpoint, or ``None`` when none is parked.

    Raises:
        ValueError: a sidecar that is not JSON with :data:`SIDECAR_KEYS`, or whose checkpoint is missing.
    """
    folder = _folder(parked)
    path = _sidecar(folder, rid)
    if not path.is_file():
        return None
    try:
        raw = json.loads(path.read_text(encoding="utf-8"))
        run = ParkedRun(**{k: raw[k] for k in SIDECAR_KEYS})
    except (ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{path} is not a parked run's sidecar ({err}); it holds {', '.join(SIDECAR_KEYS)}. "
                         f"Delete it and {rid}.pt to start that run over") from None
    if run.run_id != rid or not isinstance(run.step, int) or not run.checkpoint(folder).is_file():
        raise ValueError(f"{path} names run {run.run_id!r} at step {run.step!r}, or {run.checkpoint(folder).name} "
                         f"is missing beside it; delete both files to start run {rid} over")
    return run


def checkpoint_step(path: Path) -> int | None:
    """The env step of the checkpoint at ``path``, read safely (nothing executed); ``None`` when it is
    unreadable or holds no step."""
    try:
        step = ckpt.read(path, legacy_classes=(RunLogs,)).get("t")
    except ckpt.CheckpointError:
        return None
    return step if isinstance(step, int) and not isinstance(step, bool) else None


def parked_ids(parked: str | os.PathLike[str] | None = None) -> list[str]:
    """The run ids with a parked sidecar in ``parked`` (default :func:`parked_dir`), sorted."""
    folder = _folder(parked)
    return sorted(p.stem for p in folder.glob("*.json")) if folder.is_dir() else []


def park(rid: str, store: ResultsStore, parked: str | os.PathLike[str] | None = None) -> ParkedRun:
    """Copy run ``rid``'s checkpoint from ``store`` into ``parked`` (default :func:`parked_dir`).

    The copy is read back (safely, nothing executed) to check that it is a checkpoint of ``rid`` and to
    learn its step; only then do the checkpoint and its sidecar replace an earlier parked copy, and only
    one at the same step or an earlier one.

    Raises:
        FileNotFoundError: ``store`` holds no checkpoint of ``rid``.
        ckpt.CheckpointError: the checkpoint is unreadable or of another run (nothing is parked).
        BehindParkedError: the parked copy is at a later step (nothing is parked).
        ValueError: the parked copy's sidecar is unreadable (:func:`find`; nothing is parked).
    """
    folder = _folder(parked)
    source = store.checkpoint_file(rid)
    if not source.is_file():
        raise FileNotFoundError(f"{store.root} holds no checkpoint of run {rid}; only an unfinished run that has "
                                f"checkpointed can be parked")
    folder.mkdir(parents=True, exist_ok=True)
    staging = folder / f".{rid}.pt.parking"
    try:
        shutil.copyfile(source, staging)  # the runner replaces its checkpoint atomically: one whole file
        state = ckpt.read(staging, legacy_classes=(RunLogs,))
        if state.get("run_id") != rid:
            raise ckpt.CheckpointError(f"{source} belongs to run {state.get('run_id')!r}, not {rid}")
        run = ParkedRun(rid, int(state["t"]), staging.stat().st_size, _sha256(staging), cpu_model(),
                        time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()))
        _check_not_behind(run, find(rid, folder), store, folder)
        os.replace(staging, run.checkpoint(folder))
    finally:
        staging.unlink(missing_ok=True)
    text = json.dumps({k: getattr(run, k) for k in SIDECAR_KEYS}, indent=1) + "\n"
    atomic_write_bytes(_sidecar(folder, rid), text.encode())
    return run


def _check_not_behind(run: ParkedRun, earlier: ParkedRun | None, store: ResultsStore, folder: Path) -> None:
    """Raise :class:`BehindParkedError` when ``earlier`` (the parked copy) is further along than ``run``."""
    if earlier is not None and earlier.step > run.step:
        raise BehindParkedError(
            f"run {run.run_id} is parked at step {earlier.step:,} in {folder}, further than the checkpoint at step "
            f"{run.step:,} in {store.root}; kept the parked one (a campaign given --parked {folder} resumes from "
            f"it). To park the earlier one instead, delete {run.run_id}.pt and {run.run_id}.json there first")


def unpark(rid: str, store: ResultsStore, parked: str | os.PathLike[str] | None = None) -> ParkedRun | None:
    """Copy run ``rid``'s parked checkpoint into ``store``, where the run resumes from it; ``None`` (nothing
    copied) when none is parked, ``store`` holds the finished run, or its own checkpoint is at the same step
    or a later one. An earlier checkpoint of ``store`` is replaced (the run's live log is rewritten from the
    checkpoint it resumes); an unreadable one is moved aside, as the runner does.

    Raises:
        ValueError: the parked checkpoint does not match its sidecar's size and sha256 (nothing is copied).
    """
    folder = _folder(parked)
    run = find(rid, folder)
    target = store.checkpoint_file(rid)
    if run is None or store.is_complete(rid):
        return None
    own = checkpoint_step(target) if target.is_file() else None
    if own is not None and own >= run.step:
        return None
    source = run.checkpoint(folder)
    if source.stat().st_size != run.bytes or _sha256(source) != run.sha256:
        raise ValueError(f"{source} does not match the size and sha256 of {_sidecar(folder, rid).name}; park the "
                         f"run again or delete both files to start it over")
    if target.is_file() and own is None:
        ckpt.move_aside(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    staging = target.with_name(f".{target.name}.unparking")
    shutil.copyfile(source, staging)
    os.replace(staging, target)
    return run


def discard(rid: str, parked: str | os.PathLike[str] | None = None) -> bool:
    """Remove run ``rid``'s parked files (once it is shipped); whether there were any."""
    folder = _folder(parked)
    files = [folder / f"{rid}.pt", _sidecar(folder, rid)]
    present = [f for f in files if f.is_file()]
    for f in present:
        f.unlink()
    return bool(present)
