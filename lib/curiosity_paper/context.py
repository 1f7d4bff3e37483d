"""The notebooks' entry point: :func:`open_artifact` and the :class:`ArtifactContext` it returns.

:func:`open_artifact` is the first call of every notebook. It validates the notebook's parameters
(environment, setting, profile, seeds, buffers) and fails with a message that lists what is allowed, before
any work. The context finds the runs the artifact needs in the shipped results (``paper/results/``,
committed) and the local cache (``results/``, ignored), runs what is missing through the sweep when asked,
loads their tables, and writes the outputs with a provenance sidecar (:func:`run_commit`,
:func:`training_commits`: the commits that made a run).
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_paper import plots
from curiosity_paper.manifest import FIGURES_DIR, LOCAL_RESULTS_DIR
from curiosity_replay import paths
from curiosity_replay.experiments.config import RunConfig, available_profiles, load_config
from curiosity_replay.experiments.results import ResultsStore, atomic_write_bytes, git_commit
from curiosity_replay.experiments.sweep import Job, make_jobs, parse_buffers, parse_seeds, run_sweep
from curiosity_replay.tasks.schedules import check_env_setting
from curiosity_replay.validation import check_int

#: Seeds per profile when none are given: what the project ships for ``quick``, the paper's 8 otherwise.
DEFAULT_SEEDS: dict[str, str] = {"paper": "0-7", "quick": "0-2", "smoke": "0"}

#: Env steps per second of one run on one core of the reference machine (SAC update dominated, SPEC
#: §3.10 sizes; measured 55-70 for Pendulum): the speed a notebook that trains by itself (ensure_runs) assumes
#: for a run whose class no finished run has recorded.
TYPICAL_STEPS_PER_S = 60
#: The most env steps between two checkpoints of a run: a killed run loses at most this much work (2-6 minutes
#: of a MuJoCo run on one core, where a tenth of a 400 000-step Walker2d run is up to an hour).
CHECKPOINT_STEPS = 5_000


def checkpoint_interval(total_steps: int) -> int:
    """Env steps between checkpoints of a run of ``total_steps``: a tenth of it, at most :data:`CHECKPOINT_STEPS`."""
    return max(1, min(total_steps // 10, CHECKPOINT_STEPS))


#: What to do with runs no store holds: ``skip`` (print the command and the cost, draw what exists) or
#: ``train`` (opt-in: train them first, with a progress bar per run).
MISSING_POLICIES = ("train", "skip")
#: The policy when none is given, in a notebook's ``ensure_runs``, :func:`curiosity_paper.reproduce.reproduce`,
#: its command line and ``make reproduce``: never train unasked, since a missing grid can cost hours to days
#: (the Makefile's ``MISSING ?= skip`` is tested equal).
DEFAULT_MISSING = "skip"


class NoRunsError(RuntimeError):
    """No store holds any run of the grid a notebook asked for (with ``missing="skip"``): there is nothing to
    draw. :func:`curiosity_paper.reproduce.reproduce` reports such an entry as skipped, not failed."""


def batch_seconds(n_runs: int, run_s: float, workers: int) -> float:
    """Seconds for ``n_runs`` runs of ``run_s`` each on ``workers`` parallel workers (whole rounds)."""
    return math.ceil(n_runs / max(workers, 1)) * run_s


def parse_seed_list(seeds: str | int | Sequence[int]) -> list[int]:
    """Seeds as a notebook gives them: ``"0-2"``, ``"0,3"``, ``2`` or ``[0, 1, 2]``; all >= 0, no repeats.

    Raises:
        ValueError: a negative, non-integer or repeated seed, or an empty list.
    """
    if isinstance(seeds, str):
        out = parse_seeds(seeds)
    else:
        items = [seeds] if isinstance(seeds, int) else list(seeds)
        bad = [s for s in items if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 0]
        if bad:
            raise ValueError(f"seeds must be integers >= 0 (e.g. [0, 1, 2] or '0-2'); got {bad} in {seeds!r}")
        if len(set(items)) != len(items):
            raise ValueError(f"seeds {seeds!r} list a seed twice")
        out = [int(s) for s in items]
    if not out:
        raise ValueError("seeds is empty; give at least one seed, e.g. '0-2'")
    return out


@dataclass
class ArtifactContext:
    """What a notebook works with: validated parameters, the run grid, and output writers."""

    artifact_id: str
    env: str
    setting: str
    profile: str
    seeds: list[int]
    buffers: list[str]
    figures_dir: Path
    results_dir: Path
    shipped_dir: Path
    workers: int
    config: RunConfig
    written: list[Path] = field(default_factory=list)
    _run_ids: dict[tuple[str, int], str] = field(default_factory=dict)

    # -- runs ------------------------------------------------------------------------------------
    @property
    def stores(self) -> list[ResultsStore]:
        """Shipped results first (read-only by convention), then the local cache (where new runs go)."""
        return [ResultsStore(self.shipped_dir), ResultsStore(self.results_dir)]

    def _store_of(self, rid: str) -> ResultsStore | None:
        return next((s for s in self.stores if s.is_complete(rid)), None)

    def ensure_runs(self, checkpoint_every: int | None = None, progress: bool = True,
                    missing: str = DEFAULT_MISSING) -> pd.DataFrame:
        """Find every (buffer, seed) of the grid in the stores; train the ones no store holds yet.

        Finished runs are found by their run id (the hash of the resolved configuration), so a shipped
        run is reused exactly when its configuration equals the one asked for.

        Args:
            checkpoint_every: env steps between the checkpoints of a run it trains, so that an interrupted
                notebook resumes when run again; default
                :func:`checkpoint_interval` (a tenth of the run, at most 5 000).
            missing: ``skip`` (the default, :data:`DEFAULT_MISSING`: go on with the runs that exist; the
                returned index lists only those), ``train`` (run them through the sweep into the local
                cache) or ``error``.

        Raises:
            ValueError: ``missing`` is not one of the three, or ``error`` and runs are missing.
            NoRunsError: ``skip`` and no run exists at all.
        """
        if missing not in (*MISSING_POLICIES, "error"):
            raise ValueError(f"missing must be 'train', 'skip' or 'error'; got {missing!r}")
        every = checkpoint_every or checkpoint_interval(self.config.total_steps)
        jobs = make_jobs(self.env, self.setting, self.buffers, self.seeds, self.profile, self.results_dir, every)
        todo = [j for j in jobs if self._store_of(j.spec().run_id()) is None]
        if todo and missing == "error":
            raise ValueError(f"{len(todo)} of {len(jobs)} runs are missing: "
                             f"{', '.join(j.spec().label() for j in todo[:5])}{' ...' if len(todo) > 5 else ''}")
        if todo and missing == "train":
            print(f"{self.artifact_id}: {len(todo)} of {len(jobs)} runs are missing; training them "
                  f"({self.workers} workers) into {self.results_dir}, {self._time_to_train(todo)}, each "
                  f"checkpointing every {every:,} steps (interrupt and rerun to resume)")
            run_sweep(todo, workers=self.workers, progress=progress)
        elif todo:
            print(f"{self.artifact_id}: skipping {len(todo)} missing runs of {len(jobs)}")
        rows = []
        self._run_ids.clear()
        for job in jobs:
            rid = job.spec().run_id()
            store = self._store_of(rid)
            if store is None:
                if missing == "skip":
                    continue
                raise RuntimeError(f"run {job.spec().label()} ({rid}) did not complete; see the sweep's log above")
            meta = store.load(rid).meta
            self._run_ids[(job.buffer, job.seed)] = rid
            rows.append({"buffer": job.buffer, "seed": job.seed, "run_id": rid, "store": str(store.root),
                         "config_hash": meta.get("config_hash"), "commit": run_commit(meta),
                         "wall_time_s": meta.get("wall_time_s")})
        if not rows:
            raise NoRunsError(f"no run of {self.env} / {self.setting} ({self.profile}) exists in "
                               f"{', '.join(str(s.root) for s in self.stores)}")
        if not todo:
            print(f"{self.artifact_id}: all {len(jobs)} runs found")
        return pd.DataFrame(rows)

    def _time_to_train(self, todo: Sequence[Job]) -> str:
        """``roughly 1.2 h at an assumed ...`` (or minutes): the wall time of ``todo`` on :attr:`workers` workers at
        :data:`TYPICAL_STEPS_PER_S` per run, saying that it is an assumption (the campaign's ``--dry-run`` and
        ``make reproduce`` estimate from recorded speeds or a timed probe)."""
        seconds = batch_seconds(len(todo), self.config.total_steps / TYPICAL_STEPS_PER_S, self.workers)
        took = f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{max(1, round(seconds / 60))} min"
        return (f"roughly {took} at an assumed {TYPICAL_STEPS_PER_S} env steps/s per run (Pendulum's speed "
                "on one core; the MuJoCo environments run at 25-55, see the README's cost table)")

    def table(self, name: str, buffers: Sequence[str] | None = None) -> pd.DataFrame:
        """Table ``name`` of every run of the grid (or of ``buffers``), with the run key columns first.

        Raises:
            RuntimeError: :meth:`ensure_runs` was not called first.
        """
        if not self._run_ids:
            raise RuntimeError("call ensure_runs() before table()")
        frames = []
        for (buffer, seed), rid in self._run_ids.items():
            if buffers is not None and buffer not in buffers:
                continue
            run = self._store_of(rid).load(rid)  # type: ignore[union-attr]
            if name not in run.tables:
                continue
            frame = run.table(name)
            for key, value in (("seed", seed), ("buffer", buffer), ("run_id", rid)):
                frame.insert(0, key, value)
            frames.append(frame)
        return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()

    # -- outputs ---------------------------------------------------------------------------------
    def provenance(self, **extra: Any) -> dict[str, Any]:
        """The sidecar every output carries: parameters, config hash, seeds, runs and their commits."""
        runs: list[dict[str, Any]] = [{"buffer": b, "seed": s, "run_id": r}
                                      for (b, s), r in sorted(self._run_ids.items())]
        commits = set()
        for run in runs:
            store = self._store_of(run["run_id"])
            if store is not None:
                commits |= training_commits(store.load(run["run_id"]).meta)
        return {
            "artifact_id": self.artifact_id, "env": self.env, "setting": self.setting, "profile": self.profile,
            "seeds": self.seeds, "buffers": self.buffers, "config_hash": self.config.config_hash(),
            "runs": runs, "run_commits": sorted(str(c) for c in commits), "commit": git_commit(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **extra,
        }

    def save_figure(self, fig: Any, data: pd.DataFrame, **extra: Any) -> dict[str, Path]:
        """Write ``<id>.png``, ``.pdf``, ``.json`` (sidecar) and ``<id>.csv`` (the plotted numbers)."""
        paths = plots.save_figure(fig, self.figures_dir, self.artifact_id, self.provenance(**extra))
        paths["csv"] = self._write_csv(data)
        self.written.extend(paths.values())
        return paths

    def save_table(self, frame: pd.DataFrame, markdown: str, **extra: Any) -> dict[str, Path]:
        """Write ``<id>.csv``, ``<id>.md`` and ``<id>.json`` (sidecar)."""
        paths = {"csv": self._write_csv(frame)}
        md = self.figures_dir / f"{self.artifact_id}.md"
        atomic_write_bytes(md, markdown.encode())
        side = self.figures_dir / f"{self.artifact_id}.json"
        atomic_write_bytes(side, json.dumps(self.provenance(**extra), indent=2, sort_keys=True, default=str).encode())
        paths.update(md=md, json=side)
        self.written.extend(paths.values())
        return paths

    def _write_csv(self, frame: pd.DataFrame) -> Path:
        path = self.figures_dir / f"{self.artifact_id}.csv"
        atomic_write_bytes(path, frame.to_csv(index=False).encode())
        return path

    def check_outputs(self, data: pd.DataFrame, *, min_rows: int = 1, columns: Sequence[str] = ()) -> None:
        """The notebook's closing assertions: every output exists and is non-empty, and the numbers
        behind it have at least ``min_rows`` rows, the ``columns`` asked for, and finite values.

        Raises:
            AssertionError: naming the file or column that is wrong.
        """
        assert self.written, f"{self.artifact_id}: the notebook wrote no outputs"
        for path in self.written:
            assert path.is_file() and path.stat().st_size > 0, f"{path} is missing or empty"
        assert len(data) >= min_rows, f"{self.artifact_id}: {len(data)} rows of data, expected >= {min_rows}"
        for col in columns:
            assert col in data.columns, f"{self.artifact_id}: column {col!r} missing; has {list(data.columns)}"
        numeric = data.select_dtypes(include="number")
        assert not numeric.empty, f"{self.artifact_id}: no numeric data"
        finite = np.isfinite(numeric.to_numpy(dtype=float))
        bad = [c for c, ok in zip(numeric.columns, finite.all(axis=0), strict=True) if not ok]
        assert not bad, f"{self.artifact_id}: non-finite values in columns {bad}"


def check_profile(profile: str) -> None:
    """Raise ``ValueError`` listing the profiles (``paper/profiles/``) unless ``profile`` is one of them."""
    if profile not in available_profiles():
        raise ValueError(f"unknown profile {profile!r}; allowed: {', '.join(available_profiles())}")


def check_workers(workers: object) -> None:
    """Raise ``ValueError`` unless ``workers`` (parallel training runs) is an integer >= 1."""
    check_int("workers", workers, 1, hint="the number of parallel training runs")


def open_artifact(artifact_id: str, *, env: str, setting: str, profile: str = "quick",
                  seeds: str | int | Sequence[int] | None = None, buffers: str | Sequence[str] = "all",
                  figures: str | Path = FIGURES_DIR, results: str | Path = LOCAL_RESULTS_DIR,
                  shipped: str | Path | None = None, workers: int = 2) -> ArtifactContext:
    """Validate a notebook's parameters and return its :class:`ArtifactContext`.

    Args:
        artifact_id: names the outputs (``figures/<artifact_id>.png``); a paper id such as ``fig12``
            or any other name for a figure of your own.
        env, setting: one of the paper's pairs (Pendulum and Hopper: prolonged, frequent, sine;
            Walker2d and Meta-World: prolonged).
        profile: ``paper``, ``quick`` or ``smoke`` (``paper/profiles/``).
        seeds: ``"0-2"``, ``[0, 1, 2]``...; ``None`` takes :data:`DEFAULT_SEEDS` of the profile.
        buffers: ``"all"`` (the paper's five) or a list of :data:`curiosity_replay.algos.buffers.BUFFER_NAMES`.
        figures, results, shipped: output directory, local results cache, shipped results
            (``None`` = ``paper/results``); relative paths are taken from the repository root.
        workers: parallel runs for whatever is missing.

    Raises:
        ValueError: any parameter out of range, with the allowed values.
    """
    if not isinstance(artifact_id, str) or not artifact_id or not artifact_id.replace("_", "").isalnum():
        raise ValueError(f"artifact_id must be a non-empty name of letters, digits and '_' (e.g. 'fig12'); "
                         f"got {artifact_id!r}")
    env, setting = check_env_setting(env, setting)
    check_profile(profile)
    seed_list = parse_seed_list(DEFAULT_SEEDS.get(profile, "0") if seeds is None else seeds)
    buffer_list = parse_buffers(buffers)
    check_workers(workers)
    config = load_config(env, setting, profile)
    return ArtifactContext(artifact_id, env, setting, profile, seed_list, buffer_list, paths.resolve(figures),
                           paths.resolve(results),
                           paths.resolve(shipped if shipped is not None else paths.shipped_results_dir()),
                           workers, config)


def run_commit(meta: Mapping[str, Any]) -> str:
    """The commit that produced a run: ``run.json``'s ``provenance.git_commit`` (:func:`results.provenance`).

    Raises:
        ValueError: the run records no commit (its ``run.json`` is not one this package wrote).
    """
    commit = meta.get("provenance", {}).get("git_commit")
    if not commit:
        raise ValueError(f"run {meta.get('run_id')!r} has no provenance.git_commit in its run.json; "
                         "a run written by curiosity_replay.experiments.runner always has one")
    return str(commit)


def training_commits(meta: Mapping[str, Any]) -> set[str]:
    """The commit that stored a run (:func:`run_commit`) and each commit that trained a stretch of it
    (``provenance.segments``, which a run trained in several sessions records; ``unknown`` ones left out)."""
    segments = meta.get("provenance", {}).get("segments") or []
    return {run_commit(meta)} | {str(seg["git_commit"]) for seg in segments
                                 if isinstance(seg, dict) and seg.get("git_commit") not in (None, "unknown")}

