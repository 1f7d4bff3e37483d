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
import time
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_replay.config import RunConfig, available_profiles, load_config, paper_dir
from curiosity_replay.results import ResultsStore, atomic_write_bytes, git_commit
from curiosity_replay.schedules import ENVS, SETTINGS_BY_ENV, check_env_setting

REPO_DIR = Path(__file__).resolve().parents[2]
NOTEBOOK_DIR = REPO_DIR / "notebooks"
FIGURES_DIR = REPO_DIR / "figures"
LOCAL_RESULTS_DIR = REPO_DIR / "results"

#: Every figure and table id of the paper (Figs. 1-25, Tables 2-9; the paper has no Table 1 of data:
#: its Table 1 is the algorithm summary, counted here among the tables not reproduced).
PAPER_IDS: tuple[str, ...] = tuple(f"fig{i}" for i in range(1, 26)) + tuple(f"table{i}" for i in range(1, 10))

#: Seeds per profile when none are given: what the project ships for ``quick``, the paper's 8 otherwise.
DEFAULT_SEEDS: dict[str, str] = {"paper": "0-7", "quick": "0-2", "smoke": "0"}

ARTIFACT_KINDS = ("figure", "table")
#: Env steps per second of one run on one core of the reference machine (SAC update dominated, SPEC
#: §3.10 sizes; measured 55-70 for Pendulum): only for the time estimate printed before training.
TYPICAL_STEPS_PER_S = 60
MISSING_POLICIES = ("train", "skip")
_ENTRY_KEYS = {"id", "kind", "title", "notebook", "parameters", "outputs", "needs_runs"}


def shipped_results_dir() -> Path:
    """The committed compact results (``paper/results/``) that let the figures render without training."""
    return paper_dir() / "results"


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
        art = Artifact(entry["id"], entry["kind"], entry["title"], entry["notebook"],
                       dict(entry.get("parameters", {})), tuple(entry["outputs"]), bool(entry.get("needs_runs", True)))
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
    from curiosity_replay.sweep import parse_seeds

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


def check_env_and_setting(env: Any, setting: Any) -> tuple[str, str]:
    """The paper's (env, setting) pairs only; the error lists the settings the paper ran for ``env``."""
    if env not in ENVS:
        raise ValueError(f"unknown env {env!r}; allowed: {', '.join(ENVS)}")
    if setting not in SETTINGS_BY_ENV[env]:
        raise ValueError(f"the paper did not run the {setting!r} setting for {env!r}; "
                         f"allowed for {env}: {', '.join(SETTINGS_BY_ENV[env])}")
    return check_env_setting(env, setting)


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
        from curiosity_replay.sweep import make_jobs, run_sweep

        if missing not in ("train", "skip", "error"):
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
                commits.add(run_commit(store.load(run["run_id"]).meta))
        return {
            "artifact_id": self.artifact_id, "env": self.env, "setting": self.setting, "profile": self.profile,
            "seeds": self.seeds, "buffers": self.buffers, "config_hash": self.config.config_hash(),
            "runs": runs, "run_commits": sorted(str(c) for c in commits), "commit": git_commit(),
            "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()), **extra,
        }

    def save_figure(self, fig: Any, data: pd.DataFrame, **extra: Any) -> dict[str, Path]:
        """Write ``<id>.png``, ``.pdf``, ``.json`` (sidecar) and ``<id>.csv`` (the plotted numbers)."""
        from curiosity_replay.plots import save_figure

        paths = save_figure(fig, self.figures_dir, self.artifact_id, self.provenance(**extra))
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
        buffers: ``"all"`` (the paper's five) or a list of :data:`curiosity_replay.buffers.BUFFER_NAMES`.
        figures, results, shipped: output directory, local results cache, shipped results
            (``None`` = ``paper/results``); relative paths are taken from the repository root.
        workers: parallel runs for whatever is missing.

    Raises:
        ValueError: any parameter out of range, with the allowed values.
    """
    from curiosity_replay.sweep import parse_buffers

    if not isinstance(artifact_id, str) or not artifact_id or not artifact_id.replace("_", "").isalnum():
        raise ValueError(f"artifact_id must be a non-empty name of letters, digits and '_' (e.g. 'fig12'); "
                         f"got {artifact_id!r}")
    env, setting = check_env_and_setting(env, setting)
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
                         "a run written by curiosity_replay.experiment always has one")
    return str(commit)


#: The profile whose artifacts sit directly in ``figures/`` (what the project ships); every other
#: profile's go to ``figures/<profile>/`` so that rendering it never overwrites a shipped file (issue 12).
FLAT_PROFILE = "quick"


def profile_figures_dir(figures: Path, profile: str) -> Path:
    """Where :func:`reproduce` writes ``profile``'s artifacts: ``figures`` for ``quick``, else ``figures/<profile>``."""
    return figures if profile == FLAT_PROFILE else figures / profile


def _repo_path(p: str | Path) -> Path:
    p = Path(p)
    return p if p.is_absolute() else REPO_DIR / p


# -------------------------------------------------------------------------------------- the batch
@dataclass
class ArtifactResult:
    id: str
    status: str          # "ok", "failed" or "skipped" (no run exists and missing="skip")
    seconds: float
    outputs: list[str]
    error: str = ""


def reproduce(ids: Iterable[str] | None = None, *, profile: str = "quick", seeds: str | None = None,
              figures: str | Path | None = None, results: str | Path = LOCAL_RESULTS_DIR,
              shipped: str | Path | None = None, workers: int = 2, executed: str | Path | None = None,
              missing: str = "train", stop_on_error: bool = False, progress: bool = True) -> list[ArtifactResult]:
    """Execute the notebooks of the manifest entries ``ids`` (all by default) with papermill, in order.

    Each notebook is executed into ``<executed>/<id>.ipynb`` (default ``<figures>/executed``) with the
    entry's parameters plus ``artifact_id``, ``profile``, ``seeds``, ``figures``, ``results``,
    ``shipped`` and ``workers``. Runs that are missing are trained by the notebooks (cached, so each
    run is trained once however many figures use it).

    Args:
        figures: output folder; ``None`` = the profile's: ``figures/`` for ``quick`` (what is shipped) and
            ``figures/<profile>/`` for any other, so a paper-profile render sits beside the quick one.
        missing: ``train`` the runs no store holds, or ``skip`` them (an artifact with no run at all is
            then reported as ``skipped``).

    Returns:
        One :class:`ArtifactResult` per artifact; a failed notebook is reported, and the batch goes on
        unless ``stop_on_error``.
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
    out: list[ArtifactResult] = []
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(selected), desc=f"reproduce ({profile})", unit="artifact")
    for art in selected:
        if bar is not None:
            bar.set_postfix_str(art.id)
        params = {**art.parameters, "artifact_id": art.id, "profile": profile, "seeds": seeds,
                  "figures": str(figures_dir), "results": str(results_dir), "shipped": str(shipped_dir),
                  "workers": workers, "missing": missing}
        start = time.perf_counter()
        try:
            pm.execute_notebook(str(art.notebook_path), str(executed_dir / f"{art.id}.ipynb"), parameters=params,
                                cwd=str(REPO_DIR), progress_bar=False, kernel_name="python3")
            outputs = [o for o in art.outputs if (figures_dir / o).is_file()]
            absent = sorted(set(art.outputs) - set(outputs))
            status, error = ("ok", "") if not absent else ("failed", f"outputs not written: {absent}")
        except Exception as err:  # noqa: BLE001 - report and go on: one broken figure must not stop the rest
            status, error, outputs = "failed", _short_error(err), []
            if missing == "skip" and "no run of" in str(err):
                status, error = "skipped", "no run exists yet (make figure ID=... trains them)"
        out.append(ArtifactResult(art.id, status, time.perf_counter() - start, outputs, error))
        if bar is not None:
            bar.update(1)
        if status != "ok" and stop_on_error:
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


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_replay reproduce [--only fig10,table5] [--profile quick] [--seeds 0-2]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m curiosity_replay reproduce",
                                     description="Rebuild the paper's figures and tables with papermill.")
    parser.add_argument("--only", default=None, help="comma-separated artifact ids (default: every manifest entry)")
    parser.add_argument("--profile", default="quick", help=f"one of {', '.join(available_profiles())}")
    parser.add_argument("--seeds", default=None, help="e.g. 0-2 (default: 0-2 for quick, 0-7 for paper, 0 for smoke)")
    parser.add_argument("--figures", default=None,
                        help="output directory (default: figures/ for quick, figures/<profile>/ otherwise)")
    parser.add_argument("--results", default=str(LOCAL_RESULTS_DIR), help="local results cache (default: results/)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--workers", type=int, default=2, help="parallel training runs (default 2)")
    parser.add_argument("--missing", default="train", choices=MISSING_POLICIES,
                        help="runs no store holds: train them (default) or skip them and draw what exists")
    parser.add_argument("--list", action="store_true", help="print the manifest and exit")
    args = parser.parse_args(argv)
    try:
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
                            missing=args.missing)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    print(summary_table(results))
    return 0 if all(r.status != "failed" for r in results) else 1
