"""Rebuild the paper's figures and tables: the manifest, the notebooks' entry point, and the papermill batch.

Three layers (DESIGN.md: ``results store -> metrics -> plots -> figures``, notebooks at the end):

* :func:`load_manifest` reads ``paper/artifacts.toml``: one entry per figure or table of the paper that
  comes from data or from the code's state, naming its notebook, its parameters and its output files,
  plus the paper ids that are not reproduced and why.
* :func:`open_artifact` is the first call of every notebook. It validates the notebook's parameters
  (environment, setting, profile, seeds, buffers) and fails with a message that lists what is allowed,
  before any work. The :class:`ArtifactContext` it returns finds the runs the artifact needs in the
  shipped results (``paper/results/``, committed) and the local cache (``results/``, ignored), runs what
  is missing through the sweep, loads their tables, and writes the outputs with a provenance sidecar.
* :func:`reproduce` executes the manifest's notebooks with papermill, in order, into
  ``figures/executed/``, with a progress bar and a final summary.
"""

from __future__ import annotations

import json
import math
import os
import shlex
import sys
import tempfile
import time
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

from curiosity_paper import plots
from curiosity_paper.render import offscreen_backend_problem
from curiosity_replay import paths
from curiosity_replay.experiments.config import RunConfig, available_profiles, load_config, paper_dir
from curiosity_replay.experiments.results import (
    ResultsStore,
    RunLockedError,
    atomic_write_bytes,
    git_commit,
    run_id,
)
from curiosity_replay.experiments.runner import Experiment, RunSpec, run_experiment
from curiosity_replay.experiments.sweep import Job, make_jobs, parse_buffers, parse_seeds, run_sweep
from curiosity_replay.tasks.schedules import check_env_setting

#: Relative paths are taken from here: the checkout root, or the working directory of an installed package.
REPO_DIR = paths.base_dir()
NOTEBOOK_DIR = paths.notebook_dir()
FIGURES_DIR = paths.figures_dir()
LOCAL_RESULTS_DIR = paths.results_dir()

#: Every figure and table id of the paper (Figs. 1-25, Tables 2-9; the paper has no Table 1 of data:
#: its Table 1 is the algorithm summary, counted here among the tables not reproduced).
PAPER_IDS: tuple[str, ...] = tuple(f"fig{i}" for i in range(1, 26)) + tuple(f"table{i}" for i in range(1, 10))

#: Seeds per profile when none are given: what the project ships for ``quick``, the paper's 8 otherwise.
DEFAULT_SEEDS: dict[str, str] = {"paper": "0-7", "quick": "0-2", "smoke": "0"}

ARTIFACT_KINDS = ("figure", "table")
#: Env steps per second of one run on one core of the reference machine (SAC update dominated, SPEC
#: §3.10 sizes; measured 55-70 for Pendulum): the estimate of a notebook that trains by itself (ensure_runs).
TYPICAL_STEPS_PER_S = 60
#: What to do with runs no store holds: ``skip`` (print the command and the cost, draw what exists) or
#: ``train`` (opt-in: train them first, with a progress bar per run).
MISSING_POLICIES = ("train", "skip")
#: The policy of :func:`reproduce`, its command line and ``make reproduce`` when none is given: never train
#: unasked, since a missing grid can cost hours to days (the Makefile's ``MISSING ?= skip`` is tested equal).
DEFAULT_MISSING = "skip"
_ENTRY_KEYS = {"id", "kind", "title", "notebook", "parameters", "outputs", "needs_runs", "requires"}

shipped_results_dir = paths.shipped_results_dir


# ------------------------------------------------------------------------------------------- manifest
@dataclass(frozen=True)
class Artifact:
    """One manifest entry: a paper figure or table, the notebook that builds it and what it writes.

    ``outputs`` are file names under the figures directory; ``parameters`` are the notebook's
    parameters for this artifact (literals), to which :func:`reproduce` adds the run-wide ones
    (``artifact_id``, ``profile``, ``seeds``, the directories, ``workers``).
    """

    id: str
    kind: str
    title: str
    notebook: str
    parameters: Mapping[str, Any]
    outputs: tuple[str, ...]
    needs_runs: bool = True
    requires: tuple[str, ...] = ()

    @property
    def notebook_path(self) -> Path:
        return NOTEBOOK_DIR / self.notebook


@dataclass(frozen=True)
class Manifest:
    """Every artifact in build order, and the paper ids that are not reproduced (id -> reason)."""

    artifacts: tuple[Artifact, ...]
    not_reproduced: Mapping[str, str]
    path: Path

    def get(self, artifact_id: str) -> Artifact:
        for art in self.artifacts:
            if art.id == artifact_id:
                return art
        if artifact_id in self.not_reproduced:
            raise ValueError(f"{artifact_id} is not reproduced: {self.not_reproduced[artifact_id]}")
        raise ValueError(f"unknown artifact id {artifact_id!r}; the manifest {self.path} has: {', '.join(self.ids)}")

    @property
    def ids(self) -> tuple[str, ...]:
        return tuple(a.id for a in self.artifacts)

    def select(self, ids: Iterable[str] | None) -> list[Artifact]:
        """The artifacts named by ``ids`` (all when ``None``), in manifest order."""
        if ids is None:
            return list(self.artifacts)
        wanted = [self.get(i).id for i in ids]
        return [a for a in self.artifacts if a.id in wanted]


def load_manifest(path: str | Path | None = None) -> Manifest:
    """Read and validate ``paper/artifacts.toml``.

    Raises:
        ValueError: an entry with a missing or unknown key, a duplicate id, an unknown kind, a notebook
            that does not exist, or an id that is both reproduced and listed as not reproduced.
    """
    path = Path(path) if path is not None else paper_dir() / "artifacts.toml"
    with open(path, "rb") as f:
        data = tomllib.load(f)
    unknown = set(data) - {"artifact", "not_reproduced"}
    if unknown:
        raise ValueError(f"{path}: unknown top-level keys {sorted(unknown)}; allowed: artifact, not_reproduced")
    artifacts: list[Artifact] = []
    for i, entry in enumerate(data.get("artifact", [])):
        where = f"{path}: [[artifact]] #{i + 1} ({entry.get('id', '?')})"
        missing = {"id", "kind", "title", "notebook", "outputs"} - set(entry)
        extra = set(entry) - _ENTRY_KEYS
        if missing or extra:
            raise ValueError(f"{where}: missing keys {sorted(missing)}, unknown keys {sorted(extra)}; "
                             f"allowed: {', '.join(sorted(_ENTRY_KEYS))}")
        if entry["kind"] not in ARTIFACT_KINDS:
            raise ValueError(f"{where}: kind {entry['kind']!r} is not one of {ARTIFACT_KINDS}")
        requires = tuple(entry.get("requires", ()))
        unknown_req = sorted(set(requires) - set(REQUIREMENTS))
        if unknown_req:
            raise ValueError(f"{where}: unknown requires {unknown_req}; allowed: {', '.join(REQUIREMENTS)}")
        art = Artifact(entry["id"], entry["kind"], entry["title"], entry["notebook"],
                       dict(entry.get("parameters", {})), tuple(entry["outputs"]), bool(entry.get("needs_runs", True)),
                       requires)
        if not (NOTEBOOK_DIR / art.notebook).is_file():
            raise ValueError(f"{where}: notebook {art.notebook!r} does not exist in {NOTEBOOK_DIR}")
        if any(not o.startswith(art.id + ".") and not o.startswith(art.id + "_") for o in art.outputs):
            raise ValueError(f"{where}: every output must be named after the id, e.g. {art.id}.png")
        artifacts.append(art)
    ids = [a.id for a in artifacts]
    dupes = sorted({i for i in ids if ids.count(i) > 1})
    if dupes:
        raise ValueError(f"{path}: duplicate artifact ids {dupes}")
    not_reproduced = {str(k): str(v) for k, v in data.get("not_reproduced", {}).items()}
    both = sorted(set(ids) & set(not_reproduced))
    if both:
        raise ValueError(f"{path}: {both} are both in [[artifact]] and in [not_reproduced]")
    return Manifest(tuple(artifacts), not_reproduced, path)


# ----------------------------------------------------------------------------------- notebook entry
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
                    missing: str = "train") -> pd.DataFrame:
        """Find every (buffer, seed) of the grid in the stores; train the ones no store holds yet.

        Finished runs are found by their run id (the hash of the resolved configuration), so a shipped
        run is reused exactly when its configuration equals the one asked for.

        Args:
            missing: ``train`` (run them through the sweep into the local cache), ``skip`` (go on with
                the runs that exist; the returned index lists only those) or ``error``.

        Raises:
            ValueError: ``missing`` is not one of the three, or ``error`` and runs are missing.
            RuntimeError: ``skip`` and no run exists at all.
        """
        if missing not in (*MISSING_POLICIES, "error"):
            raise ValueError(f"missing must be 'train', 'skip' or 'error'; got {missing!r}")
        jobs = make_jobs(self.env, self.setting, self.buffers, self.seeds, self.profile, self.results_dir,
                         checkpoint_every)
        todo = [j for j in jobs if self._store_of(j.spec().run_id()) is None]
        if todo and missing == "error":
            raise ValueError(f"{len(todo)} of {len(jobs)} runs are missing: "
                             f"{', '.join(j.spec().label() for j in todo[:5])}{' ...' if len(todo) > 5 else ''}")
        if todo and missing == "train":
            hours = len(todo) * self.config.total_steps / TYPICAL_STEPS_PER_S / self.workers / 3600
            print(f"{self.artifact_id}: {len(todo)} of {len(jobs)} runs are missing; training them "
                  f"({self.workers} workers) into {self.results_dir}, roughly {hours:.1f} h at "
                  f"{TYPICAL_STEPS_PER_S} env steps/s per worker (interrupt and rerun to resume)")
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
            raise RuntimeError(f"no run of {self.env} / {self.setting} ({self.profile}) exists in "
                               f"{', '.join(str(s.root) for s in self.stores)}")
        if not todo:
            print(f"{self.artifact_id}: all {len(jobs)} runs found")
        return pd.DataFrame(rows)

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
    if profile not in available_profiles():
        raise ValueError(f"unknown profile {profile!r}; allowed: {', '.join(available_profiles())}")
    seed_list = parse_seed_list(DEFAULT_SEEDS.get(profile, "0") if seeds is None else seeds)
    buffer_list = parse_buffers(buffers)
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1; got {workers!r}")
    config = load_config(env, setting, profile)
    return ArtifactContext(artifact_id, env, setting, profile, seed_list, buffer_list, _repo_path(figures),
                           _repo_path(results), _repo_path(shipped if shipped is not None else shipped_results_dir()),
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


#: The profile whose artifacts sit directly in ``figures/`` (what the project ships); every other
#: profile's go to ``figures/<profile>/`` so that rendering it never overwrites a shipped file.
FLAT_PROFILE = "quick"


def profile_figures_dir(figures: Path, profile: str) -> Path:
    """Where :func:`reproduce` writes ``profile``'s artifacts: ``figures`` for ``quick``, else ``figures/<profile>``."""
    return figures if profile == FLAT_PROFILE else figures / profile


def _repo_path(p: str | Path) -> Path:
    return paths.resolve(p)


# ------------------------------------------------------------------------- what is missing, and its cost
def _requirement_offscreen_gl() -> str | None:
    return offscreen_backend_problem()


#: What a manifest entry may require besides runs (``requires = [...]``): name -> check returning
#: ``None`` when met, else the reason the entry is skipped.
REQUIREMENTS = {"offscreen_gl": _requirement_offscreen_gl}


@dataclass
class MissingGrid:
    """The runs of one (env, setting, profile) that no store holds, and the entries that need them.

    ``runs`` are (buffer, seed) pairs; :meth:`commands` groups them into sweeps over exactly those runs
    (a sweep only skips runs of its own ``--results`` store, so a command over the whole grid would
    train the shipped runs again).
    """

    env: str
    setting: str
    profile: str
    total_runs: int
    runs: list[tuple[str, int]] = field(default_factory=list)
    artifacts: list[str] = field(default_factory=list)
    #: artifact id -> (runs it lacks, runs it needs)
    needed: dict[str, tuple[int, int]] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"{self.env}/{self.setting}/{self.profile}"

    def groups(self) -> list[tuple[list[str], list[int]]]:
        """(buffers, seeds) rectangles covering :attr:`runs` exactly: buffers that miss the same seeds."""
        by_buffer: dict[str, list[int]] = {}
        for buffer, seed in self.runs:
            by_buffer.setdefault(buffer, []).append(seed)
        by_seeds: dict[tuple[int, ...], list[str]] = {}
        for buffer, seeds in by_buffer.items():
            by_seeds.setdefault(tuple(sorted(seeds)), []).append(buffer)
        return [(buffers, list(seeds)) for seeds, buffers in by_seeds.items()]

    def commands(self, results: Path, workers: int) -> list[str]:
        return [f"{cli_prefix()} sweep --env {self.env} --setting {self.setting} --buffers {','.join(b)} "
                f"--seeds {_seed_spec(seeds)} --profile {self.profile} --workers {workers} --results {_shown(results)}"
                for b, seeds in self.groups()]


def cli_prefix() -> str:
    """How this program is called: ``curiosity-replay`` when installed, else ``<python> -m curiosity_replay``."""
    if paths.source_checkout() is None and Path(sys.argv[0]).name == "curiosity-replay":
        return "curiosity-replay"
    return f"{shlex.quote(_shown(Path(sys.executable)))} -m curiosity_replay"


def _shown(p: Path) -> str:
    """``p`` relative to the working directory when it lies below it (shorter commands), else absolute."""
    try:
        return str(Path(p).absolute().relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def _seed_spec(seeds: Sequence[int]) -> str:
    """[0, 1, 2, 5] -> ``0-2,5`` (what ``--seeds`` parses)."""
    parts, run = [], [seeds[0]]
    for s in seeds[1:]:
        if s == run[-1] + 1:
            run.append(s)
        else:
            parts.append(run)
            run = [s]
    parts.append(run)
    return ",".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in parts)


def plan_missing(selected: Sequence[Artifact], *, profile: str, seeds: str, results: Path,
                 shipped: Path) -> dict[str, MissingGrid]:
    """Every run the ``selected`` entries need that neither ``shipped`` nor ``results`` holds, by grid key.

    Looks runs up by their run id only (no training, no table loading), so it takes a second.
    """
    stores = [ResultsStore(shipped), ResultsStore(results)]
    grids: dict[str, MissingGrid] = {}
    configs: dict[str, dict[str, Any]] = {}
    for art in selected:
        params = art.parameters
        if not art.needs_runs or "env" not in params:
            continue
        env, setting = check_env_setting(params["env"], params["setting"])
        key = f"{env}/{setting}/{profile}"
        if key not in configs:  # one resolution per grid: RunSpec.run_id of a run without overrides
            configs[key] = load_config(env, setting, profile).to_dict()
        grid_runs = [(b, s) for b in parse_buffers(params.get("buffers", "all"))
                     for s in parse_seed_list(params.get("seeds", seeds))]
        todo = [(b, s) for b, s in grid_runs
                if not any(st.is_complete(run_id(configs[key], b, s)) for st in stores)]
        grid = grids.setdefault(key, MissingGrid(env, setting, profile, len(grid_runs)))
        grid.total_runs = max(grid.total_runs, len(grid_runs))
        grid.runs.extend(r for r in todo if r not in grid.runs)
        if todo:
            grid.artifacts.append(art.id)
            grid.needed[art.id] = (len(todo), len(grid_runs))
    return {k: g for k, g in grids.items() if g.runs}


@dataclass(frozen=True)
class CostEstimate:
    """Seconds of one run of (env, setting, profile) on this machine, one torch thread (``run_s``), and the
    sentence that says how they were found (``source``: the probe's rate and evaluation time, and what
    finished runs recorded)."""

    run_s: float
    source: str


@dataclass(frozen=True)
class Probe:
    """What a timed probe of one env and profile measured: env steps per second with SAC and curiosity
    updates (``steps_per_s``), over how many timed steps (``steps``), and seconds per evaluation (``eval_s``).
    :func:`estimate_cost` turns it into a :class:`CostEstimate` per setting."""

    steps_per_s: float
    steps: int
    eval_s: float


def probe_speed(env: str, profile: str, *, probe_s: float = 4.0, buffer: str = "hrbts") -> Probe:
    """Time a short probe of a real run of ``env`` under ``profile`` on this machine, one torch thread.

    The probe builds the run (prolonged setting; by default HRBTS: SAC plus the curiosity ensemble, the
    dearest per step; ``buffer="fifo"`` times SAC alone), fills the buffer to one batch and makes 10 updates
    without timing, then times the updates for about ``probe_s`` seconds, and env steps of a deterministic
    policy for the evaluations (SPEC §3.11). The cost per step does not depend on the setting. Nothing is
    stored.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as a sweep worker runs
    try:
        with tempfile.TemporaryDirectory() as tmp:
            exp = Experiment(RunSpec(env, "prolonged", buffer, 0, profile), ResultsStore(tmp))
            cfg = exp.cfg
            # Fill one batch and make a few untimed updates (torch's first calls allocate and dispatch).
            while exp.t < min(cfg.batch_size + 10, cfg.total_steps - 1):
                exp.step()
            start, steps = time.perf_counter(), 0
            while exp.t < cfg.total_steps - 1 and (steps < 20 or time.perf_counter() - start < probe_s):
                exp.step()
                steps += 1
            rate = steps / max(time.perf_counter() - start, 1e-9)
            eval_s = _time_evaluation(exp)
    finally:
        torch.set_num_threads(threads)
    return Probe(rate, steps, eval_s)


def estimate_cost(env: str, setting: str, profile: str, probe: Probe,
                  stores: Sequence[ResultsStore] = ()) -> CostEstimate:
    """One run of (env, setting, profile): ``total_steps / steps_per_s`` plus one evaluation per
    ``eval_interval``, from ``probe``. Finished runs in ``stores`` of the same env and profile are quoted
    beside it (their ``wall_time_s`` in run.json, from the machine that trained them)."""
    cfg = load_config(env, setting, profile)
    n_evals = cfg.total_steps // cfg.eval_interval + 1
    run_s = cfg.total_steps / probe.steps_per_s + n_evals * probe.eval_s
    source = (f"timed probe on this machine now: {probe.steps} env steps with SAC + curiosity updates at "
              f"{probe.steps_per_s:.1f} steps/s (1 thread), {probe.eval_s:.1f} s per evaluation x {n_evals}, "
              f"{cfg.total_steps} steps per run")
    recorded = _recorded_rates(env, profile, stores)
    if recorded:
        source += (f"; {len(recorded)} finished {env}/{profile} runs in the stores recorded a median "
                   f"{float(np.median(recorded)):.0f} steps/s (run.json wall_time_s, the machine that trained them)")
    return CostEstimate(run_s, source)


def _time_evaluation(exp: Any, steps: int = 20) -> float:
    """Seconds of one evaluation (SPEC §3.11: every test episode stepped for ``episode_steps``), from ``steps``
    timed deterministic steps of the probe's own env: building the evaluation envs of Meta-World alone
    takes about a minute on a loaded 2-core machine, and one env step costs the same in any of them."""
    cfg = exp.cfg
    n_envs = len(exp.schedule.test_values) * cfg.eval_episodes
    obs = exp.env.reset(seed=0)[0]
    start = time.perf_counter()
    for _ in range(steps):
        action = exp.agent.act(np.asarray(obs, np.float32)[None], deterministic=True)[0]
        obs, _, term, trunc, _ = exp.env.step(action)
        if term or trunc:
            obs = exp.env.reset()[0]
    return (time.perf_counter() - start) / steps * cfg.episode_steps * n_envs


def _recorded_rates(env: str, profile: str, stores: Sequence[ResultsStore]) -> list[float]:
    rates = []
    for store in stores:
        root = Path(store.root)
        for meta_path in root.glob("*/run.json") if root.is_dir() else ():
            try:
                meta = json.loads(meta_path.read_text())
                if meta.get("env") == env and meta.get("profile") == profile and meta.get("wall_time_s"):
                    rates.append(meta["config"]["total_steps"] / meta["wall_time_s"])
            except (OSError, ValueError, KeyError, TypeError):
                continue  # a run being written, or not a run: it only informs the estimate
    return rates


def _fmt_s(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 5400 else f"{seconds / 60:.0f} min"


def batch_seconds(n_runs: int, run_s: float, workers: int) -> float:
    """Seconds for ``n_runs`` runs of ``run_s`` each on ``workers`` parallel workers (whole rounds)."""
    return math.ceil(n_runs / max(workers, 1)) * run_s


def describe_missing(grids: Mapping[str, MissingGrid], costs: Mapping[str, CostEstimate], *, results: Path,
                     workers: int, trained: bool = False) -> str:
    """The list of grids with missing runs: entries, count, exact commands and the estimated cost."""
    if not grids:
        return "Every run the selected entries need exists: nothing to train."
    total = sum(batch_seconds(len(g.runs), costs[k].run_s, workers) for k, g in grids.items() if k in costs)
    n = sum(len(g.runs) for g in grids.values())
    head = ("Trained" if trained else
            "Not trained (the default MISSING=skip; entries were drawn from the runs that exist)")
    lines = [f"{head}: {n} runs in {len(grids)} grids, about {_fmt_s(total)} on {workers} workers on this machine"]
    for key, grid in grids.items():
        cost = costs.get(key)
        est = (f"~{_fmt_s(cost.run_s)} per run, ~{_fmt_s(batch_seconds(len(grid.runs), cost.run_s, workers))} "
               f"on {workers} workers" if cost else "no estimate")
        lines.append(f"  {key}: {len(grid.runs)} of {grid.total_runs} runs missing, needed by "
                     f"{', '.join(grid.artifacts)}; {est}")
        lines.extend(f"    {c}" for c in grid.commands(results, workers))
        if cost:
            lines.append(f"    estimate: {cost.source}")
    if not trained:
        lines.append("Train them all with `make reproduce MISSING=train` (or `reproduce --missing train`), or run the "
                     "commands above (on a cluster: add --executor ray --address auto); the next `make reproduce` "
                     "finds the runs.")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------- training
def _init_worker(slots: Any) -> None:
    """Give each training worker its own line for its progress bar (tqdm reads TQDM_* defaults)."""
    os.environ["TQDM_POSITION"] = str(slots.get())
    os.environ.pop("CURIOSITY_REPLAY_NO_PROGRESS", None)


def train_one(job: Job, on_locked: str = "wait") -> dict[str, Any]:
    """Run one job with its progress bar (env steps done / total, steps/s, time left, latest evaluation
    returns) on the terminal. With ``on_locked="skip"`` a run that another process trains is left to it:
    the summary then says ``"locked": True``."""
    saved = {k: os.environ.get(k) for k in ("TQDM_MININTERVAL", "CURIOSITY_REPLAY_NO_PROGRESS")}
    os.environ.setdefault("TQDM_MININTERVAL", "2")  # a 2-core machine: do not redraw more than needed
    os.environ.pop("CURIOSITY_REPLAY_NO_PROGRESS", None)  # a sweep in this process may have set it
    start = time.perf_counter()
    try:
        stored = run_experiment(job.env, job.setting, job.buffer, job.seed, job.profile, results=job.results,
                                checkpoint_every=job.checkpoint_every, overrides=dict(job.overrides) or None,
                                progress=True, threads=1, on_locked=on_locked)
    except RunLockedError:
        return {"label": job.spec().label(), "locked": True, "wall_s": 0.0}
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value
    return {"label": job.spec().label(), "run_id": stored.run_id, "wall_s": time.perf_counter() - start}


def training_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` training processes, each drawing its progress bar on a line of its own."""
    ctx = get_context("spawn")  # as the sweep: torch and MuJoCo do not survive a fork
    slots = ctx.Queue()
    for i in range(workers):
        slots.put(i)
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(slots,))


def done_line(summary: Mapping[str, Any], count: str) -> str:
    """``[2/5] hopper/prolonged/fifo/seed0/quick done in 74 min (a278563394bd7dc4)``."""
    return f"[{count}] {summary['label']} done in {_fmt_s(summary['wall_s'])} ({summary['run_id']})"


def train_missing(grid: MissingGrid, *, results: Path, workers: int, progress: bool = True,
                  checkpoint_every: int | None = None) -> list[dict[str, Any]]:
    """Train the runs of ``grid`` into ``results``, ``workers`` at a time, each with its own progress bar.

    Runs checkpoint every tenth of their length by default, so an interrupted batch resumes.
    """
    every = checkpoint_every or max(1, load_config(grid.env, grid.setting, grid.profile).total_steps // 10)
    jobs = [Job(grid.env, grid.setting, b, s, grid.profile, str(Path(results).resolve()), every)
            for b, s in grid.runs]
    if not progress:
        return run_sweep(jobs, workers=workers, progress=False)
    done: list[dict[str, Any]] = []

    def report(summary: dict[str, Any]) -> None:
        done.append(summary)
        print(done_line(summary, f"{len(done)}/{len(jobs)}"), flush=True)

    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            report(train_one(job))
        return done
    with training_pool(workers) as pool:
        pending = {pool.submit(train_one, job) for job in jobs}
        try:
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for future in finished:
                    report(future.result())
        except BaseException:
            for future in pending:
                future.cancel()  # finished runs are stored, running ones keep their checkpoints
            raise
    return done


# -------------------------------------------------------------------------------------- the batch
@dataclass
class ArtifactResult:
    """What :func:`reproduce` did with one manifest entry: its status, seconds, the outputs written and, for
    a failed or skipped entry, why."""

    id: str
    status: str          # "ok", "failed" or "skipped" (no run exists and missing="skip", or a requirement unmet)
    seconds: float
    outputs: list[str]
    error: str = ""


class BatchResult(list[ArtifactResult]):
    """The :class:`ArtifactResult` list of :func:`reproduce`, with the missing runs and their estimates."""

    def __init__(self) -> None:
        super().__init__()
        self.missing: dict[str, MissingGrid] = {}
        self.costs: dict[str, CostEstimate] = {}
        self.trained = False


def reproduce(ids: Iterable[str] | None = None, *, profile: str = "quick", seeds: str | None = None,
              figures: str | Path | None = None, results: str | Path = LOCAL_RESULTS_DIR,
              shipped: str | Path | None = None, workers: int = 2, executed: str | Path | None = None,
              missing: str = DEFAULT_MISSING, stop_on_error: bool = False, progress: bool = True,
              estimate: bool = True) -> BatchResult:
    """Execute the notebooks of the manifest entries ``ids`` (all by default) with papermill, in order.

    Each notebook is executed into ``<executed>/<id>.ipynb`` (default ``<figures>/executed``) with the
    entry's parameters plus ``artifact_id``, ``profile``, ``seeds``, ``figures``, ``results``,
    ``shipped``, ``workers`` and ``missing``. First the runs every entry needs are looked up in the stores
    (by run id); what is missing is listed with the exact sweep commands and, with ``estimate``, its cost
    on this machine from a timed probe (:func:`probe_speed`, one per env).

    Args:
        figures: output folder; ``None`` = the profile's: ``figures/`` for ``quick`` (what is shipped) and
            ``figures/<profile>/`` for any other, so a paper-profile render sits beside the quick one.
        missing: ``skip`` (the default, :data:`DEFAULT_MISSING`): never train; an entry is drawn from the runs that
            exist, and one with no run at all is reported as ``skipped``. ``train``: train each entry's missing
            runs before its notebook, in this process's pool, with a progress bar per run.

    Returns:
        One :class:`ArtifactResult` per artifact (a :class:`BatchResult`, which also carries the missing runs
        and their estimates); a failed notebook is reported, and the batch goes on unless ``stop_on_error``.
    """
    import papermill as pm

    if missing not in MISSING_POLICIES:
        raise ValueError(f"missing must be one of {', '.join(MISSING_POLICIES)}; got {missing!r}")
    if profile not in available_profiles():
        raise ValueError(f"unknown profile {profile!r}; allowed: {', '.join(available_profiles())}")
    # Up front, not in the first notebook that trains (after the ones before it ran).
    if not isinstance(workers, int) or isinstance(workers, bool) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1 (parallel training runs); got {workers!r}")
    seeds = seeds if seeds is not None else DEFAULT_SEEDS.get(profile, "0")
    parse_seed_list(seeds)
    selected = load_manifest().select(ids)
    # No figures folder given: the profile's own (figures/ for quick, figures/<profile>/ otherwise).
    figures_dir = _repo_path(figures) if figures is not None else profile_figures_dir(FIGURES_DIR, profile)
    results_dir = _repo_path(results)
    shipped_dir = _repo_path(shipped) if shipped is not None else shipped_results_dir()
    executed_dir = (_repo_path(executed) if executed is not None
                    else profile_figures_dir(FIGURES_DIR / "executed", profile) if figures is None
                    else figures_dir / "executed")
    executed_dir.mkdir(parents=True, exist_ok=True)
    out = BatchResult()
    out.trained = missing == "train"
    out.missing = plan_missing(selected, profile=profile, seeds=seeds, results=results_dir, shipped=shipped_dir)
    if estimate:
        probes: dict[str, Probe] = {}
        for key, grid in out.missing.items():
            if grid.env not in probes:
                if progress:
                    print(f"timing a {grid.env}/{profile} probe run for the cost estimate ...", flush=True)
                probes[grid.env] = probe_speed(grid.env, profile)
            out.costs[key] = estimate_cost(grid.env, grid.setting, profile, probes[grid.env],
                                           stores=[ResultsStore(shipped_dir), ResultsStore(results_dir)])
    if progress and out.missing:
        print(describe_missing(out.missing, out.costs, results=results_dir, workers=workers,
                               trained=False).replace("Not trained", "Missing", 1), flush=True)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(selected), desc=f"reproduce ({profile})", unit="artifact")
    for art in selected:
        if bar is not None:
            bar.set_postfix_str(art.id)
        start = time.perf_counter()
        reason = next((r for r in (REQUIREMENTS[q]() for q in art.requires) if r), None)
        if reason is not None:
            out.append(ArtifactResult(art.id, "skipped", 0.0, [], reason))
            if bar is not None:
                bar.update(1)
            continue
        lacking = next((g.needed[art.id] for g in out.missing.values() if art.id in g.needed), (0, 0))
        if missing == "skip" and lacking[0] and lacking[0] == lacking[1]:  # nothing to draw: no kernel to start
            out.append(ArtifactResult(art.id, "skipped", 0.0, [], "no run exists yet (see the commands below)"))
            if bar is not None:
                bar.update(1)
            continue
        if missing == "train":
            for grid in out.missing.values():
                if art.id in grid.artifacts and not grid.artifacts.index(art.id):  # the grid's first entry
                    if bar is not None:
                        bar.write(f"{art.id}: training {len(grid.runs)} runs of {grid.key} into {results_dir}")
                    train_missing(grid, results=results_dir, workers=workers, progress=progress)
        params = {**art.parameters, "artifact_id": art.id, "profile": profile, "seeds": seeds,
                  "figures": str(figures_dir), "results": str(results_dir), "shipped": str(shipped_dir),
                  "workers": workers, "missing": missing}
        try:
            pm.execute_notebook(str(art.notebook_path), str(executed_dir / f"{art.id}.ipynb"), parameters=params,
                                cwd=str(REPO_DIR), progress_bar=False, kernel_name="python3")
            outputs = [o for o in art.outputs if (figures_dir / o).is_file()]
            absent = sorted(set(art.outputs) - set(outputs))
            status, error = ("ok", "") if not absent else ("failed", f"outputs not written: {absent}")
            if status == "ok" and lacking[0] and missing == "skip":
                error = f"drawn from {lacking[1] - lacking[0]} of {lacking[1]} runs"
        except Exception as err:  # noqa: BLE001 - report and go on: one broken figure must not stop the rest
            status, error, outputs = "failed", _short_error(err), []
            if missing == "skip" and "no run of" in str(err):
                status, error = "skipped", "no run exists yet (see the commands below)"
        out.append(ArtifactResult(art.id, status, time.perf_counter() - start, outputs, error))
        if bar is not None:
            bar.update(1)
        if status == "failed" and stop_on_error:
            break
    if bar is not None:
        bar.close()
    return out


def _short_error(err: Exception) -> str:
    text = str(err).strip().splitlines()
    tail = [line for line in text if line.strip()][-3:]
    return f"{type(err).__name__}: " + " | ".join(tail)


def summary_table(results: Sequence[ArtifactResult]) -> str:
    """The batch's closing summary, one line per artifact, and the total time."""
    lines = [f"{'artifact':<10} {'status':<7} {'seconds':>8}  outputs / error"]
    for r in results:
        lines.append(f"{r.id:<10} {r.status:<7} {r.seconds:8.1f}  {r.error or ', '.join(r.outputs)}")
    total = sum(r.seconds for r in results)
    ok = sum(r.status == "ok" for r in results)
    skipped = sum(r.status == "skipped" for r in results)
    lines.append(f"{ok} of {len(results)} artifacts produced{f', {skipped} skipped' if skipped else ''} in "
                 f"{total:.0f} s ({math.ceil(total / 60)} min)")
    return "\n".join(lines)


def closing_summary(results: BatchResult, *, results_dir: Path, workers: int) -> str:
    """:func:`summary_table`, then what was skipped: the entries and the missing runs, with commands and costs."""
    text = [summary_table(results)]
    skipped = [r for r in results if r.status == "skipped"]
    if skipped:
        text.append("Skipped: " + "; ".join(f"{r.id} ({r.error})" for r in skipped))
    if results.missing:
        text.append(describe_missing(results.missing, results.costs, results=results_dir, workers=workers,
                                     trained=results.trained))
    return "\n".join(text)


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper reproduce [--only fig10,table5] [--profile quick] [--seeds 0-2]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m curiosity_paper reproduce",
                                     description="Rebuild the paper's figures and tables with papermill.")
    parser.add_argument("--only", default=None, help="comma-separated artifact ids (default: every manifest entry)")
    parser.add_argument("--profile", default="quick", help=f"one of {', '.join(available_profiles())}")
    parser.add_argument("--seeds", default=None, help="e.g. 0-2 (default: 0-2 for quick, 0-7 for paper, 0 for smoke)")
    parser.add_argument("--figures", default=None,
                        help=f"output directory (default: {FIGURES_DIR} for quick, {FIGURES_DIR}/<profile>/ otherwise)")
    parser.add_argument("--results", default=str(LOCAL_RESULTS_DIR),
                        help=f"local results cache (default: {LOCAL_RESULTS_DIR}; ${paths.RESULTS_DIR_ENV} moves it)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--paper-dir", default=None,
                        help=f"paper directory (hyperparams/, profiles/, artifacts.toml; or ${paths.PAPER_DIR_ENV})")
    parser.add_argument("--workers", type=int, default=2, help="parallel training runs (default 2)")
    parser.add_argument("--missing", default=DEFAULT_MISSING, choices=MISSING_POLICIES,
                        help="runs no store holds: skip them (default: draw what exists, print the command and the "
                             "estimated cost of each) or train them (with a progress bar per run)")
    parser.add_argument("--no-estimate", action="store_true",
                        help="do not time a probe run per missing grid (no cost estimate)")
    parser.add_argument("--list", action="store_true", help="print the manifest and exit")
    args = parser.parse_args(argv)
    try:
        if args.paper_dir:
            paths.set_paper_dir(args.paper_dir)
        manifest = load_manifest()
        if args.list:
            for a in manifest.artifacts:
                print(f"{a.id:<8} {a.notebook:<26} {', '.join(a.outputs)}")
            for k, v in manifest.not_reproduced.items():
                print(f"{k:<8} not reproduced: {v}")
            return 0
        ids = [i.strip() for i in args.only.split(",")] if args.only else None
        results = reproduce(ids, profile=args.profile, seeds=args.seeds, figures=args.figures,
                            results=args.results, shipped=args.shipped, workers=args.workers,
                            missing=args.missing, estimate=not args.no_estimate)
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"error: {err}\n")
    print(closing_summary(results, results_dir=_repo_path(args.results), workers=args.workers))
    return 0 if all(r.status != "failed" for r in results) else 1
