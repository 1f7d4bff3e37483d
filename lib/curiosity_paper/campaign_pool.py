"""The runs a local campaign has in flight on its worker pool (:func:`curiosity_paper.campaign.train`).

A run that fails, or a next run that cannot be started (a parked checkpoint that fails its sha256, an
unreadable ``run.json``), is reported the moment it happens; from then on no run starts, the runs in flight
go on to their end (each stored, or stopped at its time limit with a checkpoint), and the campaign then
raises :class:`CampaignError`, which the command line turns into a non-zero exit after parking the runs its
time limit stopped.
"""

from __future__ import annotations

import os
import time
import traceback
from concurrent.futures import Future
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from curiosity_paper import parking
from curiosity_paper.training import done_line
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.sweep import run_job

if TYPE_CHECKING:
    from curiosity_paper.campaign import PlannedRun


class CampaignError(RuntimeError):
    """A run of the campaign failed, or the next run could not be started:
    :func:`~curiosity_paper.campaign.train` raises it once the runs then in flight have ended (the message
    says what failed, the cause is chained); ``done`` holds the summaries of the runs that ended, as that
    function returns them."""

    def __init__(self, message: str, done: list[dict[str, Any]]) -> None:
        super().__init__(message)
        self.done = done


@dataclass
class LocalRuns:
    """The runs that :func:`~curiosity_paper.campaign.train` has in flight on its worker pool (future -> run),
    the summaries of those that ended, and the first failure (its message and error), after which no run
    starts."""

    workers: int
    limit: int | None
    stop_at: float | None
    in_flight: dict[Future[dict[str, Any]], PlannedRun] = field(default_factory=dict)
    done: list[dict[str, Any]] = field(default_factory=list)
    failure: tuple[str, Exception] | None = None

    def busy(self) -> frozenset[str]:
        """The run ids in flight."""
        return frozenset(r.run_id for r in self.in_flight.values())

    def room(self) -> bool:
        """Whether another run may start: a worker is free, no run failed, and neither the limit nor the time
        limit is reached."""
        return (self.failure is None and len(self.in_flight) < self.workers
                and (self.limit is None or len(self.done) + len(self.in_flight) < self.limit)
                and (self.stop_at is None or time.time() < self.stop_at))

    def start(self, pool: Any, run: PlannedRun, results: Path, parked: str | os.PathLike[str] | None,
              curiosity_thread: bool) -> None:
        """Submit ``run`` to ``pool``, its parked checkpoint copied into ``results`` first, saying so."""
        try:
            if run.state == "parked":
                parking.unpark(run.run_id, ResultsStore(results), parked)
        except Exception as err:  # noqa: BLE001 - reported now, raised once the runs in flight end
            self.fail(f"starting {run.job.spec().label()} ({run.run_id})", err)
            return
        note = f"; {run.note}" if run.note else ""
        print(f"campaign entry {run.entry}: {run.job.spec().label()} ({run.run_id}, {run.state}{note})", flush=True)
        job = replace(run.job, curiosity_thread=curiosity_thread, stop_at=self.stop_at)
        self.in_flight[pool.submit(run_job, job, "skip", True)] = run

    def collect(self, future: Future[dict[str, Any]]) -> None:
        """Record the run of ``future``, which has ended: its summary and line, or its failure."""
        run = self.in_flight.pop(future)
        try:
            summary = future.result()
        except Exception as err:  # noqa: BLE001 - reported now, raised once the runs in flight end
            self.fail(f"run {run.job.spec().label()} ({run.run_id})", err)
            return
        if summary.get("stopped"):
            self.done.append(summary)
            print(f"{summary['label']} stopped at its time limit at step {summary['step']:,} of "
                  f"{summary['total_steps']:,}, with a checkpoint ({summary['run_id']})", flush=True)
        elif not summary.get("locked"):
            self.done.append(summary)
            print(done_line(summary, f"{sum(not s.get('stopped') for s in self.done)} trained"), flush=True)

    def fail(self, what: str, err: Exception) -> None:
        """Say at once that ``what`` failed and what happens now (no run starts; those in flight go on to their
        end); the first failure is the one that :class:`CampaignError` carries."""
        message = f"{what} failed: {type(err).__name__}: {err}"
        if not isinstance(err, (ValueError, OSError)):  # an unexpected error: its traceback helps at once
            print("".join(traceback.format_exception(err)).rstrip(), flush=True)
        going_on = (f"the {len(self.in_flight)} run(s) in flight go on to their end (Ctrl-C stops them, each "
                    f"resumable from its last checkpoint), then " if self.in_flight else "")
        print(f"campaign: {message}\ncampaign: no further run starts; {going_on}the campaign exits with this error",
              flush=True)
        self.failure = self.failure or (message, err)
