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

import hashlib
import json
import os
import platform
import subprocess
import sys
import tempfile
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

import pandas as pd

SIDECAR = "run.json"
#: Bumped whenever a change to the code changes what a run computes (a buffer rule, the training loop,
#: the logged tables), so that results and checkpoints of older code are never reused as if current.
RESULTS_VERSION = 1
PROVENANCE_PACKAGES = ("numpy", "torch", "gymnasium", "mujoco", "metaworld", "pandas", "pyarrow")


class CorruptResultsError(ValueError):
    """A results file is missing, truncated or does not match the hash its sidecar recorded."""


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


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same directory and an atomic rename."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_parquet(path: Path, frame: pd.DataFrame) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        frame.to_parquet(tmp, index=False, compression="zstd")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


#: What the pipeline itself writes (figures, shipped results, the report): changes there are outputs, not code, so
#: they do not make the commit that produced them ``+dirty`` (a batch of notebooks rewrites figures/ as it goes).
OUTPUT_PATHS = ("figures", "results", "paper/results", "paper/REPRODUCTION.md")


def git_commit(repo: Path | None = None) -> str:
    """HEAD's commit, with ``+dirty`` when tracked files other than :data:`OUTPUT_PATHS` have uncommitted
    changes; ``unknown`` outside git."""
    from curiosity_replay.paths import source_checkout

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


def provenance() -> dict[str, Any]:
    """Where a result came from: git commit, Python, platform and the versions of the key packages."""
    versions: dict[str, str | None] = {}
    for name in PROVENANCE_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {"git_commit": git_commit(), "python": sys.version.split()[0], "platform": platform.platform(),
            "packages": versions}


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


class ResultsStore:
    """Runs under one root directory (default ``results/``)."""

    def __init__(self, root: str | os.PathLike[str] = "results") -> None:
        self.root = Path(root)

    def run_dir(self, rid: str) -> Path:
        return self.root / rid

    def checkpoint_dir(self, rid: str) -> Path:
        """Where an unfinished run keeps its checkpoints (removed when it completes)."""
        return self.root / ".checkpoints" / rid

    def is_complete(self, rid: str) -> bool:
        try:
            self.load(rid)
        except (FileNotFoundError, CorruptResultsError):
            return False
        return True

    def save(self, rid: str, meta: Mapping[str, Any], tables: Mapping[str, pd.DataFrame]) -> StoredRun:
        """Write every table, then the sidecar (last, so a crash never leaves a run that looks complete).

        Raises:
            FileExistsError: a complete run with this id already exists (results are never overwritten).
        """
        if self.is_complete(rid):
            raise FileExistsError(f"results for run {rid} already exist in {self.run_dir(rid)}; "
                                  "delete that directory to recompute it")
        path = self.run_dir(rid)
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
        """Every finished run under the root (unfinished or corrupt directories are skipped)."""
        out: list[StoredRun] = []
        if not self.root.is_dir():
            return out
        for child in sorted(self.root.iterdir()):
            if child.is_dir() and not child.name.startswith("."):
                try:
                    out.append(self.load(child.name))
                except (FileNotFoundError, CorruptResultsError):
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


def _filter(frame: pd.DataFrame, filters: Mapping[str, Any]) -> pd.DataFrame:
    for key, want in filters.items():
        if key not in frame.columns:
            raise ValueError(f"unknown filter {key!r}; allowed: {', '.join(frame.columns)}")
        values = want if isinstance(want, Iterable) and not isinstance(want, str) else [want]
        frame = frame[frame[key].isin(list(values))]
    return frame.reset_index(drop=True)
