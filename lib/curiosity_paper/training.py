"""Training the missing runs of the artifact, each with its progress bar on the terminal.

The executor is the library's (:func:`curiosity_replay.experiments.sweep.run_jobs`, the one the sweep and the
campaign use too); this module adds the artifact's way of showing it: a progress bar per run and a closing
line per finished run (:func:`done_line`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from curiosity_paper.context import checkpoint_interval
from curiosity_paper.planning import MissingGrid, fmt_s
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.sweep import Job, run_jobs, run_sweep


def done_line(summary: Mapping[str, Any], count: str) -> str:
    """``[2/5] hopper/prolonged/fifo/seed0/quick done in 74 min (a278563394bd7dc4)``."""
    return f"[{count}] {summary['label']} done in {fmt_s(summary['wall_s'])} ({summary['run_id']})"


def train_missing(grid: MissingGrid, *, results: Path, workers: int, progress: bool = True,
                  checkpoint_every: int | None = None) -> list[dict[str, Any]]:
    """Train the runs of ``grid`` into ``results``, ``workers`` at a time, each with its own progress bar.

    Runs checkpoint every :func:`checkpoint_interval` steps by default, so an interrupted batch resumes.
    """
    every = checkpoint_every or checkpoint_interval(load_config(grid.env, grid.setting, grid.profile).total_steps)
    jobs = [Job(grid.env, grid.setting, b, s, grid.profile, str(Path(results).resolve()), every)
            for b, s in grid.runs]
    if not progress:
        return run_sweep(jobs, workers=workers, progress=False)
    done: list[dict[str, Any]] = []
    for summary in run_jobs(jobs, workers, on_locked="wait", progress=True):
        done.append(summary)
        print(done_line(summary, f"{len(done)}/{len(jobs)}"), flush=True)
    return done
