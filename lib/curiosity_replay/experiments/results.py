"""The results store: one directory per run, keyed by the hash of its resolved configuration.

Layout (SPEC §5.1; DESIGN.md ``results/``)::

    results/<run_id>/run.json          sidecar: run key, resolved config, hashes, provenance, wall time
    results/<run_id>/<table>.parquet   compact columnar tables (eval, composition, detector, ...)

``run_id`` is the first 16 hex digits of the sha256 of the canonical JSON of (resolved config, buffer,
seed), so the same run always lands in the same place and any change lands elsewhere. Every file is
written to a temporary name and renamed; ``run.json`` is written last and lists the sha256 of every
table, so a run directory without a valid sidecar is an unfinished run, and a table whose bytes do
not match its hash is reported as corrupt instead of being read.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow.parquet as pq

from curiosity_replay.paths import source_checkout

SIDECAR = "run.json"
#: Bumped whenever a change to the code changes what a run computes (a buffer rule, the training loop,
#: the logged tables), so that results and checkpoints of older code are never reused as if current.
RESULTS_VERSION = 1
PROVENANCE_PACKAGES = ("numpy", "torch", "gymnasium", "mujoco", "metaworld", "pandas", "pyarrow")


class CorruptResultsError(ValueError):
    """A results file is missing, truncated or does not match the hash its sidecar recorded."""


class ResultsPathError(ValueError):
    """The results folder cannot be created, is not a directory, or cannot be written."""


class RunLockedError(RuntimeError):
    """Another live process holds the lock of a run (``on_locked="skip"``)."""


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and no whitespace: the same object always gives the same bytes."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def run_id(config: Mapping[str, Any], buffer: str, seed: int) -> str:
    """Stable id of one run: sha256 of the canonical JSON of (resolved config, buffer, seed,
    :data:`RESULTS_VERSION`), 16 hex digits."""
    key = {"config": config, "buffer": buffer, "seed": seed, "results_version": RESULTS_VERSION}
    return hashlib.sha256(canonical_json(key).encode()).hexdigest()[:16]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def file_mode() -> int:
    """The mode a new file gets from ``open()``: 0666 less the process umask (usually 0644).

    ``tempfile.mkstemp`` creates 0600 files; results and figures are chmod-ed to this before the rename so
    that they are as readable as any other file the user writes."""
    # os.umask can only be read by setting it; /proc avoids even that brief change where it exists.
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return 0o666 & ~int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return 0o666 & ~mask


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and an atomic rename.

    The file gets the mode of :func:`file_mode` (0644 under the usual umask), not mkstemp's 0600."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def parquet_encodings(frame: pd.DataFrame) -> dict[str, str]:
    """The Parquet encoding of each numeric column of ``frame``: ``DELTA_BINARY_PACKED`` for integers
    (step counters compress to almost nothing) and ``BYTE_STREAM_SPLIT`` for floats (each byte of the
    float64 values in its own stream, which zstd then compresses about twice as well).

    Both are lossless: a table reads back equal to the frame that was written, bit for bit. They matter
    because the per-step detector and curiosity traces dominate a paper-length run (about 7 and 4.5 MB
    with plain zstd)."""
    out: dict[str, str] = {}
    for name, dtype in frame.dtypes.items():
        if pd.api.types.is_bool_dtype(dtype):
            continue
        if pd.api.types.is_integer_dtype(dtype):
            out[str(name)] = "DELTA_BINARY_PACKED"
        elif pd.api.types.is_float_dtype(dtype):
            out[str(name)] = "BYTE_STREAM_SPLIT"
    return out


def parquet_bytes_to(path: str | Path, frame: pd.DataFrame) -> None:
    """Write ``frame`` to ``path`` the way every results table is stored: zstd, :func:`parquet_encodings`
    for the numeric columns, dictionaries for the rest (strings, booleans)."""
    encodings = parquet_encodings(frame)
    dictionary = [str(c) for c in frame.columns if str(c) not in encodings]
    frame.to_parquet(path, index=False, compression="zstd", use_dictionary=dictionary or False,
                     column_encoding=encodings or None)


def atomic_write_parquet(path: Path, frame: pd.DataFrame) -> None:
    """Write ``frame`` to ``path`` as :func:`parquet_bytes_to` does, under a temporary name renamed into
    place, so a reader never sees a half-written table; the temporary file is removed on any failure."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        parquet_bytes_to(tmp, frame)
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def remove_temporaries(folder: Path) -> None:
    """Delete the ``.<name>.*.tmp`` files an atomic write killed half-way (SIGKILL) left in ``folder``.

    Only the holder of the run's lock writes there, so no temporary of a live writer is removed."""
    if folder.is_dir():
        for tmp in folder.glob(".*.tmp"):
            tmp.unlink(missing_ok=True)


#: What the pipeline itself writes (figures, shipped results, the report): changes there are outputs, not code, so
#: they do not make the commit that produced them ``+dirty`` (a batch of notebooks rewrites figures/ as it goes).
OUTPUT_PATHS = ("figures", "results", "paper/results", "paper/REPRODUCTION.md")


def git_commit(repo: Path | None = None) -> str:
    """HEAD's commit, with ``+dirty`` when tracked files other than :data:`OUTPUT_PATHS` have uncommitted
    changes; ``unknown`` outside git."""
    cwd = repo or source_checkout()
    if cwd is None:  # an installed wheel: no checkout to ask (a git repo above site-packages is not ours)
        return "unknown"
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10)
        if head.returncode:
            return "unknown"
        excluded = [f":(top,exclude){p}" for p in OUTPUT_PATHS]
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ":(top)", *excluded],
                               cwd=cwd, capture_output=True, text=True, timeout=10).stdout.strip()
        return head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``; ``platform.processor()`` elsewhere), e.g. ``AMD EPYC``.

    Bits of a run can differ between CPUs (MKL picks kernels per CPU), so it is part of a run's provenance."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            cpu = next((line.split(":", 1)[1].strip() for line in f if line.startswith("model name")), cpu)
    except OSError:
        pass
    return cpu


def provenance(commit: str | None = None) -> dict[str, Any]:
    """Where a result came from: git commit (``commit``, else HEAD's now), Python, platform, CPU and the
    versions of the key packages."""
    versions: dict[str, str | None] = {}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"git_commit": commit or git_commit(), "python": sys.version.split()[0], "platform": platform.platform(),
            "cpu": cpu_model(), "packages": versions}


@dataclass(frozen=True)
class StoredRun:
    """A finished run on disk: its sidecar and lazily loaded tables."""

    path: Path
    meta: dict[str, Any]

    @property
    def run_id(self) -> str:
        return str(self.meta["run_id"])

    @property
    def tables(self) -> tuple[str, ...]:
        return tuple(self.meta["files"])

    def table(self, name: str) -> pd.DataFrame:
        """Load one table, checking its bytes against the hash in the sidecar.

        Raises:
            KeyError: the run has no such table (the message lists the ones it has).
            CorruptResultsError: the file is missing or does not match its recorded hash.
        """
        if name not in self.meta["files"]:
            raise KeyError(f"run {self.run_id} has no table {name!r}; it has {sorted(self.meta['files'])}")
        path = self.path / f"{name}.parquet"
        expected = self.meta["files"][name]["sha256"]
        if not path.is_file() or _sha256(path) != expected:
            raise CorruptResultsError(
                f"{path} is missing or corrupt (its sha256 does not match {SIDECAR}); delete {self.path} "
                "and rerun to recompute it"
            )
        return pd.read_parquet(path)

    def verify(self) -> None:
        """Check every table's bytes against its recorded hash, without reading them as tables.

        Raises:
            CorruptResultsError: a table is missing or does not match its recorded hash (named in the message).
        """
        for name, entry in self.meta["files"].items():
            path = self.path / f"{name}.parquet"
            if not path.is_file() or _sha256(path) != entry["sha256"]:
                raise CorruptResultsError(f"{path} is missing or corrupt (its sha256 does not match {SIDECAR})")


class ResultsStore:
    """Runs under one root directory (default ``results/``)."""

    def __init__(self, root: str | os.PathLike[str] = "results") -> None:
        self.root = Path(root)

    def run_dir(self, rid: str) -> Path:
        return self.root / rid

    def checkpoint_dir(self, rid: str) -> Path:
        """Where an unfinished run keeps its checkpoints (removed when it completes)."""
        return self.root / ".checkpoints" / rid

    def checkpoint_file(self, rid: str) -> Path:
        """An unfinished run's checkpoint, in :meth:`checkpoint_dir`."""
        return self.checkpoint_dir(rid) / "checkpoint.pt"

    def is_complete(self, rid: str) -> bool:
        """Whether run ``rid`` finished here. A directory without ``run.json`` is an unfinished run (False).

        Raises:
            CorruptResultsError: ``run.json`` exists but is unreadable or describes another run: a damaged
                result is reported, never mistaken for a missing one (which would quietly change a figure).
        """
        try:
            self.load(rid)
        except FileNotFoundError:
            return False
        return True

    def clear_leftovers(self, rid: str) -> None:
        """Remove what a process killed after storing a finished run left: its checkpoint, the checkpoint
        folder when empty, temporaries, and its lock if that process is dead. Call only for a complete run."""
        folder = self.checkpoint_dir(rid)
        self.checkpoint_file(rid).unlink(missing_ok=True)
        remove_temporaries(folder)
        with contextlib.suppress(OSError):
            folder.rmdir()  # kept when it holds a moved-aside checkpoint, for the user to inspect
        remove_temporaries(self.run_dir(rid))
        self.lock(rid).clear_if_stale()

    def check_writable(self) -> None:
        """Check, before any compute, that the root exists (or can be created), is a directory and is
        writable, by creating and removing a probe file in it and in ``.checkpoints``.

        Raises:
            ResultsPathError: naming the path, what is wrong and how to fix it.
        """
        root = self.root
        if root.exists() and not root.is_dir():
            raise ResultsPathError(f"results path {root} exists but is not a directory; pass --results <a folder> "
                                   "(it is created if missing)")
        for folder in (root, root / ".checkpoints"):
            try:
                folder.mkdir(parents=True, exist_ok=True)
                fd, probe = tempfile.mkstemp(dir=folder, prefix=".write-probe.")
                os.close(fd)
                os.unlink(probe)
            except OSError as err:
                raise ResultsPathError(
                    f"results folder {folder} cannot be written ({err.strerror or err}); pass a writable "
                    "--results folder or fix its permissions") from err

    def lock(self, rid: str, on_locked: str = "wait", poll_s: float = 1.0) -> RunLock:
        """The per-run lock file (``.checkpoints/<rid>.lock``) as a context manager; see :class:`RunLock`."""
        return RunLock(self.root / ".checkpoints" / f"{rid}.lock", on_locked=on_locked, poll_s=poll_s)

    def save(self, rid: str, meta: Mapping[str, Any], tables: Mapping[str, pd.DataFrame]) -> StoredRun:
        """Write every table, then the sidecar (last, so a crash never leaves a run that looks complete).

        Raises:
            FileExistsError: a complete run with this id already exists (results are never overwritten).
        """
        if self.is_complete(rid):
            raise FileExistsError(f"results for run {rid} already exist in {self.run_dir(rid)}; "
                                  "delete that directory to recompute it")
        path = self.run_dir(rid)
        remove_temporaries(path)
        files = {}
        for name, frame in tables.items():
            target = path / f"{name}.parquet"
            atomic_write_parquet(target, frame)
            files[name] = {"sha256": _sha256(target), "rows": len(frame), "columns": list(map(str, frame.columns))}
        sidecar = {**meta, "run_id": rid, "files": files}
        atomic_write_bytes(path / SIDECAR, json.dumps(sidecar, indent=2, sort_keys=True, default=str).encode())
        return StoredRun(path, sidecar)

    def load(self, rid: str) -> StoredRun:
        """The finished run ``rid``.

        Raises:
            FileNotFoundError: no finished run with this id.
            CorruptResultsError: the sidecar is unreadable or belongs to another run.
        """
        path = self.run_dir(rid) / SIDECAR
        if not path.is_file():
            raise FileNotFoundError(f"no finished run {rid} under {self.root}")
        try:
            meta = json.loads(path.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise CorruptResultsError(f"{path} is not valid JSON ({err}); delete {path.parent} and rerun") from err
        if not isinstance(meta, dict) or meta.get("run_id") != rid or "files" not in meta:
            raise CorruptResultsError(f"{path} does not describe run {rid}; delete {path.parent} and rerun")
        return StoredRun(path.parent, meta)

    def runs(self) -> list[StoredRun]:
        """Every finished run under the root (directories without ``run.json`` are unfinished: skipped).

        Raises:
            CorruptResultsError: a ``run.json`` is unreadable or describes another run (named in the message).
        """
        out: list[StoredRun] = []
        if not self.root.is_dir():
            return out
        for child in sorted(self.root.iterdir()):
            if child.is_dir() and not child.name.startswith("."):
                try:
                    out.append(self.load(child.name))
                except FileNotFoundError:
                    continue
        return out

    def index(self, **filters: Any) -> pd.DataFrame:
        """One row per finished run: run_id, env, setting, buffer, seed, profile, config_hash, wall_time_s."""
        keys = ("run_id", "env", "setting", "buffer", "seed", "profile", "config_hash", "wall_time_s")
        rows = [{k: r.meta.get(k) for k in keys} for r in self.runs()]
        frame = pd.DataFrame(rows, columns=list(keys))
        return _filter(frame, filters)

    def load_table(self, name: str, **filters: Any) -> pd.DataFrame:
        """Concatenate table ``name`` of every finished run that matches ``filters`` into one tidy frame,
        with the run key columns (run_id, env, setting, buffer, seed, profile) prepended."""
        frames = []
        for _, row in self.index(**filters).iterrows():
            run = self.load(row["run_id"])
            if name not in run.tables:
                continue
            table = run.table(name)
            for key in ("profile", "seed", "buffer", "setting", "env", "run_id"):
                table.insert(0, key, row[key])
            frames.append(table)
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


# ------------------------------------------------------------------------------------ compaction
#: The sidecar of a compaction in progress: written after every rewritten table sits beside its original
#: (``.<table>.parquet.compact``) and before any of them replaces it, so an interrupted compaction is
#: finished by the next one instead of leaving tables that no sidecar describes.
COMPACTING = SIDECAR + ".compacting"
_COMPACT_SUFFIX = ".compact"


@dataclass(frozen=True)
class Compaction:
    """What :func:`compact_run` did to one run: its id, its tables' bytes before and after, and whether
    it rewrote anything (``False``: every table was stored with :func:`parquet_encodings` already)."""

    run_id: str
    bytes_before: int
    bytes_after: int
    rewritten: bool


def is_compact(path: Path, frame: pd.DataFrame) -> bool:
    """Whether the Parquet file ``path`` (holding ``frame``) stores every numeric column with the encoding
    :func:`parquet_encodings` gives it, in every row group. Decided from the file's metadata, not its
    bytes, which also record the pyarrow version that wrote them."""
    wanted = parquet_encodings(frame)
    meta = pq.ParquetFile(path).metadata
    for g in range(meta.num_row_groups):
        group = meta.row_group(g)
        for c in range(group.num_columns):
            column = group.column(c)
            encoding = wanted.get(column.path_in_schema)
            if encoding is not None and encoding not in column.encodings:
                return False
    return True


def compact_run(path: str | os.PathLike[str]) -> Compaction:
    """Rewrite the tables of the finished run in ``path`` with :func:`parquet_bytes_to` (lossless) and
    update the sha256 of each in its sidecar; the run id, the rows and every value stay as they were.

    Each rewritten table is read back and compared with the original (values, NaN positions, dtypes)
    before anything is replaced. An interrupted compaction (:data:`COMPACTING` present) is finished first.

    Raises:
        FileNotFoundError: ``path`` holds no finished run.
        CorruptResultsError: the sidecar is unreadable or names another run than the folder, or a table
            does not match its recorded hash, or does not read back equal.
    """
    folder = Path(path)
    if (folder / COMPACTING).is_file():
        _finish_compaction(folder)
    if not (folder / SIDECAR).is_file():
        raise FileNotFoundError(f"{folder} holds no finished run (no {SIDECAR})")
    run = ResultsStore(folder.parent).load(folder.name)  # the same sidecar checks as every reader's
    before = after = 0
    staged: dict[str, str] = {}
    for name in run.tables:
        target = folder / f"{name}.parquet"
        frame = run.table(name)  # checks the recorded sha256
        before += target.stat().st_size
        if is_compact(target, frame):
            after += target.stat().st_size
            continue
        staged_path = folder / f".{name}.parquet{_COMPACT_SUFFIX}"
        parquet_bytes_to(staged_path, frame)
        back = pd.read_parquet(staged_path)
        if not (back.equals(frame) and list(back.dtypes) == list(frame.dtypes)):
            staged_path.unlink()
            raise CorruptResultsError(f"{target} does not read back equal after rewriting it; left unchanged")
        os.chmod(staged_path, file_mode())
        staged[name] = _sha256(staged_path)
        after += staged_path.stat().st_size
    if not staged:
        return Compaction(run.run_id, before, after, False)
    meta = json.loads(json.dumps(run.meta))
    for name, digest in staged.items():
        meta["files"][name]["sha256"] = digest
    meta["compacted"] = {"git_commit": git_commit(), "time": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime())}
    atomic_write_bytes(folder / COMPACTING, json.dumps(meta, indent=2, sort_keys=True, default=str).encode())
    _finish_compaction(folder)
    return Compaction(run.run_id, before, after, True)


def _finish_compaction(folder: Path) -> None:
    """Move each staged table of ``folder`` onto its original, then the new sidecar onto ``run.json``."""
    journal = folder / COMPACTING
    meta = json.loads(journal.read_text())
    for name, entry in meta["files"].items():
        target = folder / f"{name}.parquet"
        staged = folder / f".{name}.parquet{_COMPACT_SUFFIX}"
        if staged.is_file() and _sha256(staged) == entry["sha256"]:
            os.replace(staged, target)  # staged and verified: no need to hash it again under its new name
        elif not target.is_file() or _sha256(target) != entry["sha256"]:
            raise CorruptResultsError(f"{target} matches neither its old nor its new hash; restore {folder} "
                                      f"(git checkout, or rerun the run) and delete {journal}")
    os.replace(journal, folder / SIDECAR)


# ----------------------------------------------------------------------------------------- run locks
LOCKED_POLICIES = ("wait", "skip")


def _proc_start(pid: int) -> str | None:
    """The start time of process ``pid`` in clock ticks (field 22 of /proc/<pid>/stat), None if unknown."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat.rsplit(")", 1)[-1].split()[19]


def _pid_alive(pid: int, start: str | None) -> bool:
    """Whether ``pid`` runs on this host and is the same process that wrote the lock (same start time)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass  # exists, owned by someone else
    now = _proc_start(pid)
    return start is None or now is None or now == start


class RunLock:
    """A lock file created with ``O_CREAT | O_EXCL`` holding ``{"pid", "host", "start", "time"}``.

    Two processes training the same run (two sweeps on one results folder, a Ray cluster on a shared
    filesystem) would both spend the compute and race to store it; the lock makes the second one wait
    (``on_locked="wait"``, polling every ``poll_s`` seconds) or raise :class:`RunLockedError` (``"skip"``).
    A lock whose process is dead on this host (a SIGKILL) is stale and taken over; a lock from another
    host is respected (its owner cannot be checked from here). The file is removed on exit, also on an
    exception. Taking over goes through a rename to a unique name, so two processes never both take it.
    """

    def __init__(self, path: Path, on_locked: str = "wait", poll_s: float = 1.0) -> None:
        if on_locked not in LOCKED_POLICIES:
            raise ValueError(f"on_locked must be one of {', '.join(LOCKED_POLICIES)}; got {on_locked!r}")
        self.path, self.on_locked, self.poll_s = path, on_locked, poll_s
        self.held = False

    def _record(self) -> dict[str, Any]:
        pid = os.getpid()
        return {"pid": pid, "host": platform.node(), "start": _proc_start(pid), "time": time.time()}

    def _try_create(self) -> bool:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            return False
        with os.fdopen(fd, "w") as f:
            json.dump(self._record(), f)
        return True

    def holder(self) -> dict[str, Any] | None:
        """The lock file's record; ``{}`` when it is unreadable (being written or damaged), None if absent."""
        try:
            data = json.loads(self.path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, ValueError):
            return {}
        return data if isinstance(data, dict) else {}

    def _stale(self, holder: dict[str, Any]) -> bool:
        if not holder:
            # Unreadable: a writer between O_EXCL and its write, or a torn file. Stale only once old.
            try:
                return time.time() - self.path.stat().st_mtime > 60
            except FileNotFoundError:
                return False
        pid = holder.get("pid")
        if holder.get("host") != platform.node() or not isinstance(pid, int) or pid <= 0:
            return False
        return pid != os.getpid() and not _pid_alive(pid, holder.get("start"))

    def _take_over(self) -> None:
        """Move a stale lock aside (atomically; only one contender's rename succeeds) and drop it."""
        aside = self.path.with_name(f"{self.path.name}.stale-{os.getpid()}-{time.monotonic_ns()}")
        try:
            os.rename(self.path, aside)
        except FileNotFoundError:
            return
        # Another contender may have replaced the stale lock with its live one just before the rename.
        moved = None
        with contextlib.suppress(OSError, ValueError):
            moved = json.loads(aside.read_text())
        if isinstance(moved, dict) and moved and not self._stale(moved):
            with contextlib.suppress(OSError):
                os.link(aside, self.path)  # put the live lock back (fails if yet another one exists)
        aside.unlink(missing_ok=True)

    def live_holder(self) -> dict[str, Any] | None:
        """The record of the process holding the lock, if it is alive (or on another host, which cannot be
        checked from here); ``None`` when the lock is free or its holder is dead."""
        holder = self.holder()
        if holder is None or self._stale(holder):
            return None
        return holder

    def clear_if_stale(self) -> None:
        """Remove the lock file if its process is dead (a live holder's lock is left alone)."""
        holder = self.holder()
        if holder and self._stale(holder):
            self._take_over()

    def acquire(self) -> None:
        announced = False
        while not self._try_create():
            holder = self.holder()
            if holder is None:
                continue  # released just now
            if self._stale(holder):
                self._take_over()
                continue
            if self.on_locked == "skip":
                raise RunLockedError(f"{self.path} is held by pid {holder.get('pid')} on {holder.get('host')}; "
                                     "that process is training this run")
            if not announced:
                print(f"curiosity_replay: waiting for {self.path} (pid {holder.get('pid')} on {holder.get('host')} "
                      "is training this run)", file=sys.stderr, flush=True)
                announced = True
            time.sleep(self.poll_s)
        self.held = True

    def release(self) -> None:
        if self.held:
            holder = self.holder()
            if holder and holder.get("pid") == os.getpid() and holder.get("host") == platform.node():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> RunLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def _filter(frame: pd.DataFrame, filters: Mapping[str, Any]) -> pd.DataFrame:
    for key, want in filters.items():
        if key not in frame.columns:
            raise ValueError(f"unknown filter {key!r}; allowed: {', '.join(frame.columns)}")
        values = want if isinstance(want, Iterable) and not isinstance(want, str) else [want]
        frame = frame[frame[key].isin(list(values))]
    return frame.reset_index(drop=True)
