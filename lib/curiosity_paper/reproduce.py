"""The papermill batch: :func:`reproduce` executes the manifest's notebooks, in order, into ``figures/executed/``.

Before the first notebook it looks up the runs every selected entry needs (:mod:`curiosity_paper.planning`)
and, with ``missing="train"``, trains them (:mod:`curiosity_paper.training`); then it executes each
notebook with papermill, with a progress bar, and ends with a summary (:func:`closing_summary`). The
command line is :mod:`curiosity_paper.reproduce_cli`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from curiosity_paper.context import (
    DEFAULT_MISSING,
    DEFAULT_SEEDS,
    MISSING_POLICIES,
    NoRunsError,
    check_profile,
    check_workers,
    parse_seed_list,
)
from curiosity_paper.manifest import (
    FIGURES_DIR,
    LOCAL_RESULTS_DIR,
    REPO_DIR,
    REQUIREMENTS,
    Artifact,
    load_manifest,
    profile_figures_dir,
)
from curiosity_paper.planning import (
    CostEstimate,
    MissingGrid,
    Probe,
    describe_missing,
    estimate_cost,
    plan_missing,
    probe_speed,
)
from curiosity_paper.training import train_missing
from curiosity_replay import paths
from curiosity_replay.experiments.results import ResultsStore

#: Why an entry with no run at all is skipped under ``missing="skip"``.
NO_RUN_YET = "no run exists yet (see the commands below)"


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
    if missing not in MISSING_POLICIES:
        raise ValueError(f"missing must be one of {', '.join(MISSING_POLICIES)}; got {missing!r}")
    check_profile(profile)
    check_workers(workers)  # up front, not in the first notebook that trains (after the ones before it ran)
    seeds = seeds if seeds is not None else DEFAULT_SEEDS.get(profile, "0")
    parse_seed_list(seeds)
    selected = load_manifest().select(ids)
    batch = _Batch(profile=profile, seeds=seeds, workers=workers, missing=missing,
                   figures=paths.resolve(figures) if figures is not None else profile_figures_dir(FIGURES_DIR, profile),
                   results=paths.resolve(results),
                   shipped=paths.resolve(shipped) if shipped is not None else paths.shipped_results_dir(),
                   executed=(paths.resolve(executed) if executed is not None
                             else profile_figures_dir(FIGURES_DIR / "executed", profile) if figures is None
                             else None))
    assert batch.executed is not None  # set by _Batch.__post_init__
    # Output and results paths that are files are refused here, not by a traceback at the first mkdir or by
    # the first notebook that trains (after the notebooks before it wrote their outputs).
    paths.check_folder("--figures", batch.figures)
    paths.check_folder("--figures" if executed is None else "executed", batch.executed)
    paths.check_folder("--results", batch.results)
    batch.executed.mkdir(parents=True, exist_ok=True)
    out = BatchResult()
    out.trained = missing == "train"
    out.missing = plan_missing(selected, profile=profile, seeds=seeds, results=batch.results, shipped=batch.shipped)
    if estimate:
        out.costs = _estimate(out.missing, profile, [ResultsStore(batch.shipped), ResultsStore(batch.results)],
                              progress)
    if progress and out.missing:
        print(describe_missing(out.missing, out.costs, results=batch.results, workers=workers, state="missing"),
              flush=True)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(selected), desc=f"reproduce ({profile})", unit="artifact")
    for art in selected:
        if bar is not None:
            bar.set_postfix_str(art.id)
        result = batch.run(art, out.missing, bar)
        out.append(result)
        if bar is not None:
            bar.update(1)
        if result.status == "failed" and stop_on_error:
            break
    if bar is not None:
        bar.close()
    return out


def _estimate(grids: Mapping[str, MissingGrid], profile: str, stores: Sequence[ResultsStore],
              progress: bool) -> dict[str, CostEstimate]:
    """The cost of one run of each grid, from a timed probe per env (:func:`probe_speed`)."""
    probes: dict[str, Probe] = {}
    costs: dict[str, CostEstimate] = {}
    for key, grid in grids.items():
        if grid.env not in probes:
            if progress:
                print(f"timing a {grid.env}/{profile} probe run for the cost estimate ...", flush=True)
            probes[grid.env] = probe_speed(grid.env, profile)
        costs[key] = estimate_cost(grid.env, grid.setting, profile, probes[grid.env], stores=stores)
    return costs


@dataclass
class _Batch:
    """The run-wide settings of one :func:`reproduce` call and the execution of one entry under them."""

    profile: str
    seeds: str
    workers: int
    missing: str
    figures: Path
    results: Path
    shipped: Path
    executed: Path | None  # None: <figures>/executed

    def __post_init__(self) -> None:
        if self.executed is None:
            self.executed = self.figures / "executed"

    def run(self, art: Artifact, grids: Mapping[str, MissingGrid], bar: Any) -> ArtifactResult:
        """Train what ``art`` lacks (``missing="train"``), execute its notebook and check its outputs."""
        import papermill as pm

        start = time.perf_counter()
        reason = next((r for r in (REQUIREMENTS[q]() for q in art.requires) if r), None)
        if reason is not None:
            return ArtifactResult(art.id, "skipped", 0.0, [], reason)
        lacking = next((g.needed[art.id] for g in grids.values() if art.id in g.needed), (0, 0))
        if self.missing == "skip" and lacking[0] and lacking[0] == lacking[1]:  # nothing to draw: no kernel
            return ArtifactResult(art.id, "skipped", 0.0, [], NO_RUN_YET)
        if self.missing == "train":
            for grid in grids.values():
                if art.id in grid.artifacts and not grid.artifacts.index(art.id):  # the grid's first entry
                    if bar is not None:
                        bar.write(f"{art.id}: training {len(grid.runs)} runs of {grid.key} into {self.results}")
                    train_missing(grid, results=self.results, workers=self.workers, progress=bar is not None)
        params = {**art.parameters, "artifact_id": art.id, "profile": self.profile, "seeds": self.seeds,
                  "figures": str(self.figures), "results": str(self.results), "shipped": str(self.shipped),
                  "workers": self.workers, "missing": self.missing}
        assert self.executed is not None
        try:
            pm.execute_notebook(str(art.notebook_path), str(self.executed / f"{art.id}.ipynb"), parameters=params,
                                cwd=str(REPO_DIR), progress_bar=False, kernel_name="python3")
        except pm.PapermillExecutionError as err:
            # The kernel's exception arrives by its class name: NoRunsError means nothing to draw, not a bug.
            if self.missing == "skip" and err.ename == NoRunsError.__name__:
                return ArtifactResult(art.id, "skipped", time.perf_counter() - start, [], NO_RUN_YET)
            return ArtifactResult(art.id, "failed", time.perf_counter() - start, [], _short_error(err))
        except Exception as err:  # noqa: BLE001 - report and go on: one broken figure must not stop the rest
            return ArtifactResult(art.id, "failed", time.perf_counter() - start, [], _short_error(err))
        outputs = [o for o in art.outputs if (self.figures / o).is_file()]
        absent = sorted(set(art.outputs) - set(outputs))
        status, error = ("ok", "") if not absent else ("failed", f"outputs not written: {absent}")
        if status == "ok" and lacking[0] and self.missing == "skip":
            error = f"drawn from {lacking[1] - lacking[0]} of {lacking[1]} runs"
        return ArtifactResult(art.id, status, time.perf_counter() - start, outputs, error)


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
                                     state="trained" if results.trained else "not_trained"))
    return "\n".join(text)

