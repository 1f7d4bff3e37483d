"""Shipping a finished run: from a results folder (which may lie outside the clone) into ``paper/results/``.

:func:`ship` compacts the run, recomputes its id from its configuration, checks every table against its
recorded sha256 and moves it, leaving a record in the results folder of where it went
(:func:`shipped_elsewhere`), so that a campaign of another clone on the same folder
(:mod:`curiosity_paper.campaign`) does not train it again.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from curiosity_paper import parking
from curiosity_paper.context import run_commit, training_commits
from curiosity_replay import paths
from curiosity_replay.experiments.results import (
    SIDECAR,
    CorruptResultsError,
    ResultsStore,
    StoredRun,
    atomic_write_bytes,
    compact_run,
    run_id,
)

#: The folder of a results folder where :func:`ship` records each run it moved out, and to where.
SHIP_RECORDS = ".shipped"

#: What a shipped run leaves behind: the live log, the heartbeat and hidden files (``shutil.copytree``'s
#: ``ignore`` callable: (directory, names) -> the names not copied).
NOT_SHIPPED = shutil.ignore_patterns("live.csv", "progress.json", ".*")


def _ship_record(results: Path, rid: str) -> Path:
    return results / SHIP_RECORDS / f"{rid}.json"


def _record_shipping(source: ResultsStore, rid: str, shipped: Path) -> None:
    record = {"run_id": rid, "shipped_to": str(shipped.resolve()), "time": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    atomic_write_bytes(_ship_record(source.root, rid), json.dumps(record, indent=1).encode())


def shipped_elsewhere(store: ResultsStore, rid: str) -> ResultsStore | None:
    """The store that :func:`ship` moved run ``rid`` of ``store`` into, while it still holds the finished run
    (``None`` otherwise, and for an unreadable record).

    A campaign running from another clone than the one that shipped the run sees neither the run in its
    results folder nor in its own ``paper/results/``; without this record it would train the run again.

    Raises:
        CorruptResultsError: the shipped copy is damaged (reported, as everywhere, never taken for missing).
    """
    try:
        record = json.loads(_ship_record(store.root, rid).read_text())
        target = ResultsStore(Path(record["shipped_to"]))
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return target if target.is_complete(rid) else None


def ship(run_ids: Sequence[str], results: str | os.PathLike[str],
         shipped: str | os.PathLike[str] | None = None, parked: str | os.PathLike[str] | None = None,
         say: Callable[[str], None] | None = None) -> list[str]:
    """Move the finished runs ``run_ids`` of ``results`` into ``shipped`` (default ``paper/results/``) and
    remove their parked checkpoints from ``parked`` (default ``paper/parked/``).

    Each run is compacted (:func:`~curiosity_replay.experiments.results.compact_run`), its id recomputed
    from the configuration, buffer and seed its ``run.json`` stores, and every table read and checked
    against its recorded sha256, before it is copied to a temporary folder beside its target, the copy checked
    file by file and hash by hash, and renamed; the source is removed last (also when the target already
    holds exactly its files), leaving a record in ``results/.shipped/`` of where the run went
    (:func:`shipped_elsewhere`: a campaign from another clone does not train it again). Returns the lines
    that say what was shipped, each also handed to ``say`` as soon as its run is shipped (so that a later
    run's error does not hide what moved before it). A run id listed twice is shipped once.

    Raises:
        FileNotFoundError: a run that ``results`` does not hold finished.
        CorruptResultsError: a run whose id does not match its configuration, whose table does not match
            its hash, or whose copy differs from it (nothing of it is shipped, the source stays).
        ValueError: a run trained (in whole or in part) from uncommitted code (``+dirty``).
        FileExistsError: ``shipped`` already holds that run id with other contents.
    """
    src_store = ResultsStore(results)
    dst_root = Path(shipped if shipped is not None else paths.shipped_results_dir())
    lines: list[str] = []

    def note(line: str) -> None:
        lines.append(line)
        if say is not None:
            say(line)

    for rid in dict.fromkeys(run_ids):
        _check_shippable(src_store.load(rid))  # before compaction rewrites any file of a run that cannot ship
        compact_run(src_store.run_dir(rid))
        run = src_store.load(rid)
        meta = run.meta
        run.verify()
        target = dst_root / rid
        if target.exists():
            if _same_files(run.path, target):
                _record_shipping(src_store, rid, dst_root)
                shutil.rmtree(run.path)
                note(f"{rid}: already shipped with the same files; removed from {src_store.root}")
                continue
            raise FileExistsError(f"{target} exists with other contents; compare it with {run.path} by hand")
        staging = dst_root / f".{rid}.shipping"
        shutil.rmtree(staging, ignore_errors=True)
        shutil.copytree(run.path, staging, ignore=NOT_SHIPPED)
        _check_copy(run.path, staging)
        os.replace(staging, target)
        ResultsStore(dst_root).load(rid).verify()  # the shipped copy reads back as the same finished run
        _record_shipping(src_store, rid, dst_root)
        shutil.rmtree(run.path)
        size = sum(p.stat().st_size for p in target.iterdir())
        unparked = " and its parked checkpoint removed" if parking.discard(rid, parked) else ""
        note(f"{rid}: {meta['env']}/{meta['setting']}/{meta['buffer']}/seed{meta['seed']}/{meta['profile']}"
             f" shipped to {target} ({size / 1e6:.2f} MB, {meta['wall_time_s']:.0f} s wall){unparked}")
    return lines


def _check_shippable(run: StoredRun) -> None:
    """Raise unless ``run``'s id matches its configuration and every commit that trained it is a commit.

    Raises:
        CorruptResultsError: the configuration hashes to another run id.
        ValueError: a segment of the run was trained from uncommitted code (``+dirty``).
    """
    meta, rid = run.meta, run.run_id
    if run_id(meta["config"], meta["buffer"], int(meta["seed"])) != rid:
        raise CorruptResultsError(f"{run.path}: its run.json configuration hashes to another run id than "
                                  f"{rid}; it is not shipped")
    commits = [run_commit(meta), *training_commits(meta)]
    if not all(re.fullmatch(r"[0-9a-f]{40}", c) for c in commits):
        raise ValueError(f"{rid} was trained from a tree that is not a commit ({', '.join(sorted(set(commits)))}):"
                         " a shipped run names the commit that made it; train it again from a clean checkout")


def _shipped_names(run_dir: Path) -> list[str]:
    """The files of ``run_dir`` that a shipped copy holds (the live log, the heartbeat and dotfiles stay)."""
    names = [p.name for p in run_dir.iterdir()]
    return sorted(set(names) - NOT_SHIPPED(str(run_dir), names))


def _same_files(source: Path, copy: Path) -> bool:
    """Whether ``copy`` holds exactly the files of ``source`` that ship, byte for byte (so deleting
    ``source`` loses nothing)."""
    names = _shipped_names(source)
    return (copy.is_dir() and sorted(p.name for p in copy.iterdir()) == names
            and all((copy / n).is_file() and (source / n).read_bytes() == (copy / n).read_bytes() for n in names))


def _check_copy(source: Path, copy: Path) -> None:
    """Check the copy of a finished run before it takes its place: the same files, and every table's hash.

    Raises:
        CorruptResultsError: the copy differs from ``source`` (it is removed; ``source`` stays).
    """
    if _same_files(source, copy):
        try:
            StoredRun(copy, json.loads((copy / SIDECAR).read_text())).verify()
            return
        except CorruptResultsError:
            pass
    shutil.rmtree(copy, ignore_errors=True)
    raise CorruptResultsError(f"the copy of {source} into {copy.parent} differs from it; nothing was shipped, "
                              f"{source} is left as it was")
