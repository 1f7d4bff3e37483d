"""The campaign: the runs still to compute, in priority order, trained a few at a time and shipped by one command.

``paper/campaign.toml`` is the project's queue of work. Each ``[[entry]]`` names a grid slice (env, setting,
profile, buffers, seeds and optional ``set`` overrides) and why it is there; the file's order is the order
in which the runs are trained. Four operations read it:

* :func:`plan` looks every run up by its id (no training, no table loading) and gives its state:
  ``shipped`` (in ``paper/results/``), ``finished`` (in the campaign's results folder, waiting to be
  shipped), ``training`` (a live process holds its lock), ``interrupted`` (a checkpoint resumes it),
  ``parked`` (its checkpoint is in ``paper/parked/``, :mod:`curiosity_paper.parking`; where both folders
  hold one, the state names the one further along) or ``missing`` (a run without a checkpoint too);
  :func:`format_plan` adds the CPU hours left, from the speeds that finished runs of the same env, profile
  and curiosity class recorded, else those of the other class scaled by the curiosity ensemble's recorded
  cost, or a timed probe on this machine where none did.
* :func:`train` trains the first runs of the plan that are neither shipped, finished nor trained by another
  process, ``workers`` at a time in plan order, each with its progress bar (steps, steps/s, time left,
  latest evaluation returns), checkpointing every tenth of its length or every 5 000 steps if sooner
  (:func:`~curiosity_paper.context.checkpoint_interval`), so a killed campaign resumes; a parked run's
  checkpoint is copied into the results folder first, so a run outlives the machine that started it. With
  a time budget (:class:`Budget`, ``--hours``) it starts only the runs whose estimated time left fits in
  what remains, so a machine or job with a time limit finishes what it starts; with a time limit
  (``--stop-after``) every run stops at it with a checkpoint, which the command line then parks, so a run
  longer than a session trains over several. A failed run is reported at once, no run starts after it,
  and the campaign ends with an error once the runs in flight have ended (:mod:`curiosity_paper.campaign_pool`).
* :func:`park` copies the checkpoints of the unfinished runs into the parked folder (``--parked DIR``,
  outside the clone), never over a parked checkpoint further along.
* :func:`ship` moves finished runs into ``paper/results/``: compacted, the run id recomputed from the stored
  configuration, every table checked against its recorded sha256, copied under a temporary name and renamed,
  so a shipped run is never half-written; the source folder goes only after the copy checks out, and its
  parked checkpoint, if any, last.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from curiosity_paper import parking
from curiosity_paper.campaign_pool import CampaignError, LocalRuns
from curiosity_paper.context import checkpoint_interval
from curiosity_paper.planning import cli_prefix, probe_speed, wall_seconds
from curiosity_paper.shipping import ship, shipped_elsewhere
from curiosity_replay import paths
from curiosity_replay.algos.buffers import CURIOSITY_BUFFERS
from curiosity_replay.experiments.cli import set_flags
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.livelog import CSV_NAME
from curiosity_replay.experiments.results import (
    ResultsStore,
)
from curiosity_replay.experiments.runner import check_stop_at
from curiosity_replay.experiments.status import RunStatus, check_results_folder, run_status
from curiosity_replay.experiments.sweep import (
    CURIOSITY_THREAD_HELP,
    EXECUTORS,
    Job,
    check_executor,
    job_run_id,
    parse_buffers,
    parse_seeds,
    run_sweep,
    worker_pool,
)
from curiosity_replay.extras import MissingExtraError
from curiosity_replay.validation import check_bool, check_hours

#: The keys an ``[[entry]]`` of the campaign file may hold (``set`` and ``why`` are optional).
ENTRY_KEYS = ("env", "setting", "profile", "buffers", "seeds", "set", "why")
#: The states of a planned run, in the order of the work (see the module docstring).
STATES = ("shipped", "finished", "training", "interrupted", "parked", "missing")
#: States whose runs the campaign trains (an ``interrupted`` or ``parked`` run resumes from its checkpoint).
TO_TRAIN = ("interrupted", "parked", "missing")
#: States of the runs whose ``step`` says how far they got.
UNDER_WAY = ("training", "interrupted", "parked")


def campaign_file() -> Path:
    """``paper/campaign.toml`` of the paper directory in use (:func:`curiosity_replay.paths.paper_dir`)."""
    return paths.paper_dir() / "campaign.toml"


@dataclass(frozen=True)
class Entry:
    """One ``[[entry]]`` of the campaign file: the runs (buffer x seed) of one (env, setting, profile, set)."""

    env: str
    setting: str
    profile: str
    buffers: tuple[str, ...]
    seeds: tuple[int, ...]
    overrides: tuple[tuple[str, Any], ...] = ()
    why: str = ""

    def title(self) -> str:
        """``env/setting/profile buffers seeds s --set KEY=VALUE ...``, each override written as ``--set``
        reads it back (:func:`~curiosity_replay.experiments.cli.parse_set`), so a reader can copy it."""
        extra = "".join(f" --set {flag}" for flag in set_flags(self.overrides))
        return (f"{self.env}/{self.setting}/{self.profile} {','.join(self.buffers)} "
                f"seeds {','.join(map(str, self.seeds))}{extra}")

    def jobs(self, results: Path) -> list[Job]:
        """One job per (buffer, seed), checkpointing every
        :func:`~curiosity_paper.context.checkpoint_interval` steps."""
        cfg = load_config(self.env, self.setting, self.profile, dict(self.overrides) or None)
        every = checkpoint_interval(cfg.total_steps)
        return [Job(self.env, self.setting, b, s, self.profile, str(results), every, self.overrides)
                for b in self.buffers for s in self.seeds]


def _entry(raw: Any, where: str) -> Entry:
    """An :class:`Entry` from one table of the campaign file, every field checked (``where`` names it)."""
    if not isinstance(raw, dict):
        raise ValueError(f"{where} is not a table; write [[entry]] with env, setting, profile, buffers, seeds")
    unknown = sorted(set(raw) - set(ENTRY_KEYS))
    missing = [k for k in ENTRY_KEYS[:5] if k not in raw]
    if unknown or missing:
        raise ValueError(f"{where}: unknown keys {unknown} / missing keys {missing}; an entry has "
                         f"{', '.join(ENTRY_KEYS[:5])} and optionally set, why")
    for key in ("env", "setting", "profile"):
        if not isinstance(raw[key], str):
            raise ValueError(f"{where}: {key} must be a string; got {raw[key]!r}")
    overrides = raw.get("set", {})
    if not isinstance(overrides, dict):
        raise ValueError(f"{where}: set must be a table of config overrides, e.g. set = {{ time_scale = 1.0 }}")
    buffers = raw["buffers"] if isinstance(raw["buffers"], (str, list)) else None
    seeds = raw["seeds"]
    if buffers is None or not isinstance(seeds, (str, int)) or isinstance(seeds, bool):
        raise ValueError(f"{where}: buffers is 'all', 'fifo,hrb' or a list of names, seeds is '0-2', '0,3' or "
                         f"an integer; got buffers={raw['buffers']!r}, seeds={seeds!r}")
    if isinstance(buffers, list) and (not buffers or not all(isinstance(b, str) for b in buffers)
                                      or len(set(buffers)) != len(buffers)):
        raise ValueError(f"{where}: buffers must be 'all' or a non-empty list of distinct names such as "
                         f"['fifo', 'hrb']; got {buffers!r}")
    if not isinstance(raw.get("why", ""), str):
        raise ValueError(f"{where}: why must be a string (what the entry is for); got {raw['why']!r}")
    try:
        frozen = tuple(sorted((k, tuple(v) if isinstance(v, list) else v) for k, v in overrides.items()))
        entry = Entry(raw["env"], raw["setting"], raw["profile"], tuple(parse_buffers(buffers)),
                      tuple(parse_seeds(str(seeds))), frozen, str(raw.get("why", "")))
        load_config(entry.env, entry.setting, entry.profile, dict(frozen) or None)
    except (ValueError, FileNotFoundError) as err:
        raise ValueError(f"{where}: {err}") from None
    return entry


def load_campaign(path: str | os.PathLike[str] | None = None) -> list[Entry]:
    """The entries of the campaign file ``path`` (default :func:`campaign_file`), in the file's order.

    The file is TOML data (never executed): a list ``[[entry]]`` of tables with the keys of
    :data:`ENTRY_KEYS`. Every entry is resolved to its configuration here, so a typo fails before any work.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not TOML, no entries, or an entry with an unknown or missing key or a bad value (the
            message names the file and the entry's number).
    """
    file = Path(path) if path is not None else campaign_file()
    if not file.is_file():
        what = "is a folder" if file.is_dir() else "does not exist"
        raise FileNotFoundError(f"campaign file {file} {what}; pass --file <campaign.toml>")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as err:
        raise ValueError(f"{file} is not valid TOML: {err}") from None
    extra = sorted(set(data) - {"entry"})
    if extra or not isinstance(data.get("entry"), list) or not data["entry"]:
        raise ValueError(f"{file}: the campaign is a list of [[entry]] tables and nothing else; found keys "
                         f"{sorted(data)}")
    return [_entry(raw, f"{file} entry {i}") for i, raw in enumerate(data["entry"], 1)]


@dataclass(frozen=True)
class PlannedRun:
    """One run of the campaign and where it stands (``state`` is one of :data:`STATES`)."""

    entry: int  # 1-based number of its entry in the campaign file
    job: Job
    run_id: str
    state: str
    step: int | None = None
    total_steps: int | None = None
    steps_per_s: float | None = None
    wall_s: float | None = None  # a shipped or finished run's wall time (its run.json)
    shipped_to: Path | None = None  # a run shipped into another clone's paper/results/ (its ship record)
    note: str = ""  # which checkpoint it resumes from, where both folders hold one

    @property
    def name(self) -> str:
        return f"{self.job.buffer}/seed{self.job.seed}"

    @property
    def curiosity(self) -> bool:
        return self.job.buffer in CURIOSITY_BUFFERS


def plan(entries: Sequence[Entry], results: str | os.PathLike[str],
         shipped: str | os.PathLike[str] | None = None,
         parked: str | os.PathLike[str] | None = None) -> list[PlannedRun]:
    """Every run of ``entries`` once (the first entry that lists it), with its state, in campaign order
    (``shipped`` and ``parked`` default to ``paper/results/`` and ``paper/parked/``)."""
    root = Path(results).resolve()
    shipped_store = ResultsStore(shipped if shipped is not None else paths.shipped_results_dir())
    parked_root = Path(parked) if parked is not None else parking.parked_dir()
    store = ResultsStore(root)
    out: list[PlannedRun] = []
    seen: set[str] = set()
    for number, entry in enumerate(entries, 1):
        for job in entry.jobs(root):
            rid = job_run_id(job)
            if rid in seen:
                continue
            seen.add(rid)
            out.append(_planned(number, job, rid, store, shipped_store, parked_root))
    return out


def _planned(number: int, job: Job, rid: str, store: ResultsStore, shipped: ResultsStore,
             parked: Path) -> PlannedRun:
    """Run ``rid``'s state: shipped, finished, training, or else resumable from the further of the results
    folder's checkpoint and the parked one (a run with neither starts from step 0: ``missing``)."""
    for done, state in ((shipped, "shipped"), (store, "finished")):
        if done.is_complete(rid):
            return PlannedRun(number, job, rid, state, wall_s=_wall_s(done, rid))
    elsewhere = shipped_elsewhere(store, rid)
    if elsewhere is not None:
        return PlannedRun(number, job, rid, "shipped", wall_s=_wall_s(elsewhere, rid), shipped_to=elsewhere.root)
    if not (store.run_dir(rid).is_dir() or store.checkpoint_file(rid).is_file()):
        at = parking.find(rid, parked)
        return PlannedRun(number, job, rid, "parked", at.step) if at else PlannedRun(number, job, rid, "missing")
    status = run_status(store, rid)
    if status.state == "training":
        return PlannedRun(number, job, rid, "training", status.step, status.total_steps, status.steps_per_s)
    at = parking.find(rid, parked)
    if at is not None:
        return _further_of(number, job, rid, store, status, at)
    if status.state != "interrupted":  # no checkpoint: it starts again from step 0, whatever its heartbeat says
        return PlannedRun(number, job, rid, "missing", None, status.total_steps)
    step = status.checkpoint_step if status.checkpoint_step is not None else status.step
    return PlannedRun(number, job, rid, "interrupted", step, status.total_steps, status.steps_per_s)


def _further_of(number: int, job: Job, rid: str, store: ResultsStore, status: RunStatus,
                at: parking.ParkedRun) -> PlannedRun:
    """Run ``rid`` to resume from the further of its checkpoint in ``store`` (read for its step) and its parked
    one ``at``, a tie going to ``store``'s; the note says which, and where the other stands (none on a tie: the
    two are the same checkpoint)."""
    own = parking.checkpoint_step(store.checkpoint_file(rid)) if status.state == "interrupted" else None
    if own is not None and own >= at.step:
        note = f"the parked checkpoint is at step {at.step:,}; it resumes from this folder's" if own > at.step else ""
        return PlannedRun(number, job, rid, "interrupted", own, status.total_steps, status.steps_per_s, note=note)
    why = (f"this folder's checkpoint is at step {own:,}" if own is not None else
           "this folder's checkpoint is unreadable" if status.state == "interrupted" else
           "this folder has no checkpoint")
    return PlannedRun(number, job, rid, "parked", at.step, status.total_steps,
                      note=f"{why}; it resumes from the parked one")


def _wall_s(store: ResultsStore, rid: str) -> float | None:
    """A finished run's ``wall_time_s`` from its ``run.json`` (None where unreadable)."""
    try:
        return float(json.loads((store.run_dir(rid) / "run.json").read_text())["wall_time_s"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


# ------------------------------------------------------------------------------------------- cost
def recorded_speeds(stores: Sequence[ResultsStore]) -> dict[tuple[str, str, bool], float]:
    """Median env steps per wall second (evaluations included) of the finished runs in ``stores``, keyed by
    (env, profile, whether the buffer trains the curiosity ensemble), from each ``run.json``.

    Runs trained with ``--set`` overrides (the sizing runs, the variants beyond the paper) count only for a
    class that no run without overrides represents: a sizing run is one task at another length, and the
    ones on record ran at about 0.6 times the speed of their env's grid runs.
    """
    plain: dict[tuple[str, str, bool], list[float]] = {}
    varied: dict[tuple[str, str, bool], list[float]] = {}
    for store in stores:
        root = Path(store.root)
        for meta_path in sorted(root.glob("*/run.json")) if root.is_dir() else ():
            try:
                meta = json.loads(meta_path.read_text())
                key = (meta["env"], meta["profile"], meta["buffer"] in CURIOSITY_BUFFERS)
                rate = meta["config"]["total_steps"] / meta["wall_time_s"]
                (varied if meta.get("overrides") else plain).setdefault(key, []).append(rate)
            except (OSError, ValueError, KeyError, TypeError, ZeroDivisionError):
                continue  # a run being written, or not a run: it only informs the estimate
    return {key: statistics.median(plain.get(key) or varied[key]) for key in {*plain, *varied}}


def curiosity_cost(speeds: Mapping[tuple[str, str, bool], float]) -> float | None:
    """The median, over the (env, profile) pairs whose runs of both classes are on record, of the speed with
    the curiosity ensemble divided by the speed without it (None when no pair has both). Pairs with different
    numbers of ensemble members share the one median, so the estimate it scales is coarse."""
    ratios = [speed / speeds[(env, profile, False)] for (env, profile, curious), speed in speeds.items()
              if curious and (env, profile, False) in speeds]
    return statistics.median(ratios) if ratios else None


def seconds_left(runs: Sequence[PlannedRun], speeds: Mapping[tuple[str, str, bool], float],
                 probe: bool = True, probed: dict[tuple[str, str, bool], float] | None = None
                 ) -> dict[str, tuple[float, str]]:
    """Run id -> (wall seconds left on one core, where the speed came from) for every run still to train.

    The speed is the run's own heartbeat while it trains or where it was interrupted (the speed it last
    had), else the recorded median of its class
    (:func:`recorded_speeds`), else the recorded median of the other class of its env and profile scaled by
    :func:`curiosity_cost` (speeds recorded under the same loads, where a probe on a machine busy with other
    runs is not), else (with ``probe``) a timed probe of a real run of its class on this machine
    (:func:`curiosity_paper.planning.probe_speed`: SAC updates, and curiosity updates for the buffers that
    train the ensemble; ``probed`` keeps the probed speeds between calls). A run with no speed from any of
    these is left out.
    """
    probed = {} if probed is None else probed
    out: dict[str, tuple[float, str]] = {}
    cost = curiosity_cost(speeds)
    for run in runs:
        if run.state in ("shipped", "finished"):
            continue
        cfg = load_config(run.job.env, run.job.setting, run.job.profile, dict(run.job.overrides) or None)
        left = cfg.total_steps - (run.step or 0)
        key = (run.job.env, run.job.profile, run.curiosity)
        other = (run.job.env, run.job.profile, not run.curiosity)
        if run.state in ("training", "interrupted") and run.steps_per_s:
            out[run.run_id] = (left / run.steps_per_s, "its heartbeat")
        elif key in speeds:
            out[run.run_id] = (left / speeds[key], "recorded runs")
        elif other in speeds and cost:
            speed = speeds[other] * cost if run.curiosity else speeds[other] / cost
            out[run.run_id] = (left / speed, f"recorded runs without curiosity x {cost:.2f}, its measured cost"
                               if run.curiosity else f"recorded runs with curiosity / {cost:.2f}, its measured cost")
        elif probe:
            if key not in probed:
                p = probe_speed(run.job.env, run.job.profile, buffer="hrbts" if run.curiosity else "fifo")
                n_evals = cfg.total_steps // cfg.eval_interval + 1
                probed[key] = cfg.total_steps / (cfg.total_steps / p.steps_per_s + n_evals * p.eval_s)
            out[run.run_id] = (left / probed[key], "probe")
    return out


def seconds_left_here(runs: Sequence[PlannedRun], probed: dict[tuple[str, str, bool], float] | None = None
                      ) -> dict[str, tuple[float, str]]:
    """:func:`seconds_left` by this machine's speeds alone: a run's own heartbeat, else a timed probe of its
    class here (``probed`` keeps them between calls). Recorded speeds are left out: they come from the
    machines that trained the shipped runs, which differ from one another by up to a factor of 3."""
    return seconds_left(runs, {}, probe=True, probed=probed)


#: Why ``--hours`` or ``--stop-after`` and the Ray executor do not go together (:func:`train` and the command
#: line say it).
TIME_LIMITS_NOT_FOR_RAY = ("--hours and --stop-after are for the local executor; a Ray cluster's scheduler sets "
                           "its own time limits")


class Budget:
    """A campaign's time budget (``--hours``): a run starts only where its estimated wall time left fits in
    what remains of the budget, so that a campaign given the time its machine or cluster job has finishes
    what it starts; a run that does not fit keeps its place in the order for the next campaign, and the
    campaign goes on to the next run that fits.

    Args:
        hours: the budget, from now; a positive finite number.
        estimate: run -> (wall seconds left, where the speed came from), or None where there is no estimate
            (such a run never fits); default :func:`seconds_left_here` (its probes kept for the budget's life).
        clock: seconds, monotonic (a test passes its own).
    """

    def __init__(self, hours: float,
                 estimate: Callable[[PlannedRun], tuple[float, str] | None] | None = None,
                 clock: Callable[[], float] = time.monotonic) -> None:
        hours = check_hours("--hours", hours)
        probed: dict[tuple[str, str, bool], float] = {}
        self.estimate = estimate or (lambda run: seconds_left_here([run], probed).get(run.run_id))
        self.clock = clock
        self.deadline = clock() + 3600.0 * hours
        self._said: set[str] = set()

    def remaining_s(self) -> float:
        """Seconds left of the budget (negative once it is spent)."""
        return self.deadline - self.clock()

    def fits(self, run: PlannedRun) -> bool:
        """Whether ``run``'s estimated wall time left fits in what remains; the first time a run does not,
        a line says why."""
        estimate = self.estimate(run)
        if estimate is not None and estimate[0] <= self.remaining_s():
            return True
        if run.run_id not in self._said:
            self._said.add(run.run_id)
            why = (f"~{estimate[0] / 3600:.1f} h left ({estimate[1]})" if estimate is not None
                   else "no estimate of its time")
            print(f"campaign: {run.job.spec().label()} ({run.run_id}) not started: {why}, "
                  f"{max(self.remaining_s(), 0.0) / 3600:.1f} h of the budget remain", flush=True)
        return False


def budget_starts(runs: Sequence[PlannedRun], left: Mapping[str, tuple[float, str]], workers: int,
                  hours: float) -> list[PlannedRun]:
    """The runs a campaign with ``workers`` workers and a budget of ``hours`` would start, in order, if each
    took its estimated time left (``left``, from :func:`seconds_left`): each run to train goes, in plan
    order, to the worker that is free first, where it fits in what then remains of the budget (the rule of
    :class:`Budget`, on simulated time)."""
    free = [0.0] * workers
    budget_s = 3600.0 * hours
    starts = []
    for run in runs:
        if run.state not in TO_TRAIN or run.run_id not in left:
            continue
        worker = min(range(workers), key=free.__getitem__)
        if free[worker] + left[run.run_id][0] <= budget_s:
            free[worker] += left[run.run_id][0]
            starts.append(run)
    return starts


def _latest_returns(store: ResultsStore, rid: str) -> str:
    """``R0=812 R1=40 R2=3 at 30,000``: the last evaluation in a run's live CSV ('' when none yet)."""
    path = store.run_dir(rid) / CSV_NAME
    try:
        lines = path.read_text(encoding="utf-8").splitlines()[1:]
    except OSError:
        return ""
    last: dict[str, float] = {}
    at = None
    for line in reversed(lines):
        step, tag, value = (line.split(",") + ["", ""])[:3]
        if not tag.startswith("eval/return/task"):
            continue
        if at is None:
            at = step
        if step != at:
            break
        last[tag.removeprefix("eval/return/task")] = float(value)
    return " ".join(f"R{k}={v:.0f}" for k, v in sorted(last.items())) + (f" at {int(at):,}" if at else "")


def format_plan(entries: Sequence[Entry], runs: Sequence[PlannedRun], left: Mapping[str, tuple[float, str]],
                results: Path, workers: int, locations: str = "") -> str:
    """The ``--dry-run`` text: each entry with its runs' states, then the CPU hours left in all.

    ``locations``: the ``--file`` / ``--parked`` arguments the listing was made with, repeated in the ship
    command it suggests (without them that command would plan another campaign and ship nothing)."""
    store = ResultsStore(results)
    lines = [f"campaign: {len(runs)} runs in {len(entries)} entries; results folder {results}"]
    for number, entry in enumerate(entries, 1):
        lines.append(f"{number}. {entry.title()}" + (f": {entry.why}" if entry.why else ""))
        for run in (r for r in runs if r.entry == number):
            where = run.state
            if run.state in UNDER_WAY and run.step is not None:
                where += f" at step {run.step:,}" + (f"/{run.total_steps:,}" if run.total_steps else "")
                returns = _latest_returns(store, run.run_id)
                where += f" ({returns})" if returns else ""
            where += f" ({run.note})" if run.note else ""
            if run.wall_s is not None:
                where += f" ({run.wall_s:,.0f} s wall, {run.wall_s / 3600:.1f} h)"
            if run.shipped_to is not None:
                where += f" into {run.shipped_to}"
            cost = left.get(run.run_id)
            est = f", ~{cost[0] / 3600:.1f} CPU h left ({cost[1]})" if cost else ""
            lines.append(f"   {run.name:<14} {run.run_id}  {where}{est}")
    counts = {s: sum(r.state == s for r in runs) for s in STATES}
    to_train = [r for r in runs if r.state not in ("shipped", "finished")]
    lines.append(", ".join(f"{n} {s}" for s, n in counts.items()) + "; " + _hours_left(to_train, left, workers))
    if counts["finished"]:
        lines.append(f"ship the finished runs: {cli_prefix().replace('curiosity_replay', 'curiosity_paper')}"
                     f" campaign --results {results}{locations} --ship")
    return "\n".join(lines)


def _hours_left(runs: Sequence[PlannedRun], left: Mapping[str, tuple[float, str]], workers: int) -> str:
    """``about 2.3 CPU hours left, 1.4 h on 2 workers``: the estimates of ``runs`` summed, and the time until
    ``workers`` workers end them (:func:`~curiosity_paper.planning.wall_seconds`: never less than the longest
    run); ``unknown`` where no run has an estimate."""
    known = [left[r.run_id][0] for r in runs if r.run_id in left]
    unknown = len(runs) - len(known)
    without = f" ({unknown} runs without an estimate)" if unknown else ""
    if unknown and not known:
        return f"CPU hours left unknown{without}"
    return (f"about {sum(known) / 3600:.1f} CPU hours left, {wall_seconds(known, workers) / 3600:.1f} h on "
            f"{workers} workers{without}")


# ------------------------------------------------------------------------------------------ train
def next_run(entries: Sequence[Entry], results: Path, shipped: str | os.PathLike[str] | None = None,
             busy: frozenset[str] = frozenset(), parked: str | os.PathLike[str] | None = None,
             budget: Budget | None = None) -> PlannedRun | None:
    """The first run of the plan that is :data:`TO_TRAIN`, not in ``busy`` and, with a ``budget``, fits in
    it (``None``: nothing is left)."""
    runs = plan(entries, results, shipped, parked)
    return next((r for r in runs if r.state in TO_TRAIN and r.run_id not in busy
                 and (budget is None or budget.fits(r))), None)


def train(entries: Sequence[Entry], results: Path, *, workers: int = 2, executor: str = "local",
          address: str | None = None, limit: int | None = None,
          shipped: str | os.PathLike[str] | None = None,
          reload: Callable[[], Sequence[Entry]] | None = None,
          parked: str | os.PathLike[str] | None = None, budget: Budget | None = None,
          curiosity_thread: bool = False, stop_at: float | None = None) -> list[dict[str, Any]]:
    """Train the runs of the plan that are :data:`TO_TRAIN`, in plan order, ``workers`` at a time; with a
    ``budget``, only those that fit in what remains of it when a worker is free (:class:`Budget`); with
    ``curiosity_thread``, each curiosity run's ensemble steps on a second thread (one worker per two cores).

    The plan is read again before each run starts, so a run that another process (a second campaign, a
    sweep) took up meanwhile is left to it, and a run shipped meanwhile is not trained again; with
    ``reload`` (the command line passes the campaign file's loader) the entries are read again too, so an
    entry added to the file while a long campaign runs takes its place in the order (a file that no longer
    parses is reported and the last good entries are kept). ``limit``
    caps how many runs this call starts. A ``parked`` run's checkpoint is copied into ``results`` before it
    starts (:func:`curiosity_paper.parking.unpark`). With ``executor="ray"`` the runs to train go to the
    cluster as one sweep (:func:`curiosity_replay.experiments.sweep.run_sweep`). With ``stop_at`` (a
    ``time.time()`` deadline) every run still training then checkpoints at its next episode end and stops,
    and no run starts after it; its summary says ``"stopped": True`` (see :func:`park`). A run that fails, or
    a next run that cannot be started, is reported at once; then no run starts, the runs in flight go on to
    their end, and :class:`~curiosity_paper.campaign_pool.CampaignError` is raised
    (:mod:`curiosity_paper.campaign_pool`).

    Returns the summary of every run it trained or stopped (:func:`~curiosity_replay.experiments.sweep.run_job`).
    """
    check_executor(executor, address)
    check_bool("curiosity_thread", curiosity_thread)
    stop_at = check_stop_at(stop_at)
    if executor == "ray" and (budget is not None or stop_at is not None):
        raise ValueError(TIME_LIMITS_NOT_FOR_RAY)
    if executor == "ray":
        runs = [r for r in plan(entries, results, shipped, parked) if r.state in TO_TRAIN][:limit]
        for parked_run in (r for r in runs if r.state == "parked"):
            parking.unpark(parked_run.run_id, ResultsStore(results), parked)
        jobs = [replace(r.job, curiosity_thread=curiosity_thread) for r in runs]
        return run_sweep(jobs, workers=workers, executor="ray", address=address) if jobs else []
    local = LocalRuns(workers, limit, stop_at)
    with worker_pool(workers, progress=True) as pool:
        while True:
            try:
                while local.room():
                    entries = _reread(reload, entries)
                    run = next_run(entries, results, shipped, local.busy(), parked, budget)
                    if run is None:
                        break
                    local.start(pool, run, results, parked, curiosity_thread)
            except Exception as err:  # noqa: BLE001 - reported now, raised once the runs in flight end
                local.fail("planning the next run", err)
            if not local.in_flight:
                break
            finished, _ = wait(local.in_flight, return_when=FIRST_COMPLETED)
            for future in finished:
                local.collect(future)
    if local.failure is not None:
        raise CampaignError(local.failure[0], local.done) from local.failure[1]
    return local.done


def _reread(reload: Callable[[], Sequence[Entry]] | None, entries: Sequence[Entry]) -> Sequence[Entry]:
    """``reload()``, or ``entries`` (with a warning) when there is no loader or the file no longer parses."""
    if reload is None:
        return entries
    try:
        return reload()
    except (ValueError, FileNotFoundError) as err:
        print(f"campaign file not re-read ({err}); going on with the entries read before", flush=True)
        return entries


# ------------------------------------------------------------------------------------------- park
def park(runs: Sequence[PlannedRun], results: str | os.PathLike[str],
         parked: str | os.PathLike[str] | None = None) -> list[str]:
    """Park the checkpoint of every run of ``runs`` that is ``training`` or ``interrupted`` in ``results``
    (:func:`curiosity_paper.parking.park`); returns the lines that say what was parked. A run whose parked
    checkpoint is further along keeps it, and its line says so (nothing is replaced or lost)."""
    store = ResultsStore(results)
    lines = []
    for run in runs:
        label, total = run.job.spec().label(), f"/{run.total_steps:,}" if run.total_steps else ""
        if run.state == "parked" and store.checkpoint_file(run.run_id).is_file():
            lines.append(f"{run.run_id}: {label} not parked again: kept the parked checkpoint at step "
                         f"{run.step:,}{total} ({run.note})")
        elif run.state in ("training", "interrupted") and store.checkpoint_file(run.run_id).is_file():
            try:
                at = parking.park(run.run_id, store, parked)
            except parking.BehindParkedError as err:
                lines.append(f"{run.run_id}: {label} not parked: {err}")
                continue
            lines.append(f"{run.run_id}: {label} parked at step {at.step:,}{total} ({at.bytes / 1e6:.1f} MB)")
    return lines


# ------------------------------------------------------------------------------------ command line
CLI_DESCRIPTION = """\
Train the runs that paper/campaign.toml lists and no store holds, in the file's order, WORKERS at a time,
each resuming its checkpoint, in a results folder that may lie outside the clone.

  --dry-run        every run with its state (shipped, finished, training, interrupted or parked at
                   step s, missing) and the CPU hours left
  --hours H        start only the runs whose estimated time left fits in what remains of H hours
                   (a session or a cluster job with a time limit finishes what it starts)
  --stop-after H   every run stops at H hours with a checkpoint, parked into --parked: a run longer
                   than a session trains over several, and nothing is lost at the limit
  --curiosity-thread
                   each curiosity run steps its ensemble on a second thread: with --workers 1 on two
                   cores, one HRBTS or HCB run goes about 1.4x as fast (the same numbers)
  --ship           move the finished runs into paper/results/, each checked against its hashes
  --park           copy the unfinished runs' checkpoints into --parked DIR: keep it on storage that
                   outlives this machine, and give the next campaign the same --parked to resume them;
                   a parked checkpoint is never replaced by one at an earlier step

Where the results folder and --parked both hold a checkpoint of a run, it resumes from the one further
along (--dry-run and the line that starts it say which). A run that fails, or a run that cannot start (a
parked checkpoint that fails its sha256), is reported at once; then no run starts, the runs in flight go
on to their end (stored, or stopped by --stop-after and parked), and the campaign exits with status 1.
"""


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m curiosity_paper campaign", description=CLI_DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--file", default=None, help=f"the campaign file (default {campaign_file()})")
    parser.add_argument("--results", default=None,
                        help=f"results folder of the campaign's runs, may lie outside the clone "
                             f"(default {paths.results_dir()})")
    parser.add_argument("--workers", type=int, default=2, help="runs at a time (one core each; default 2)")
    parser.add_argument("--executor", default="local", choices=EXECUTORS)
    parser.add_argument("--address", default=None, help="Ray cluster address (with --executor ray)")
    parser.add_argument("--limit", type=int, default=None, help="start at most this many runs (the first ones)")
    parser.add_argument("--curiosity-thread", action="store_true", help=CURIOSITY_THREAD_HELP)
    parser.add_argument("--hours", type=float, default=None,
                        help="a time budget: start only the runs whose time left, estimated by this machine's "
                             "speed (a run's heartbeat, else a timed probe of its class), fits in what remains "
                             "of HOURS (the others keep their place for the next campaign); with --dry-run, "
                             "list the runs that would start")
    parser.add_argument("--stop-after", type=float, default=None, metavar="HOURS",
                        help="a time limit: after HOURS every run checkpoints at its next episode end and stops, "
                             "no run starts, and the stopped runs are parked into --parked (the next campaign "
                             "resumes them)")
    # One mode at a time: a --dry-run beside --ship would otherwise ship (and --park beside --ship be dropped).
    mode = parser.add_mutually_exclusive_group()
    mode.add_argument("--dry-run", action="store_true", help="list every run with its state and the CPU hours left")
    parser.add_argument("--no-probe", action="store_true",
                        help="with --dry-run: no timed probe for classes of runs without a recorded speed")
    mode.add_argument("--ship", nargs="*", metavar="RUN_ID", default=None,
                        help="move finished runs (default: every finished run of the campaign) into paper/results/")
    parser.add_argument("--parked", default=None, metavar="DIR",
                        help="where parked checkpoints live (default paper/parked/; a folder that outlives the "
                             "machine, outside the clone, keeps large checkpoints out of git)")
    mode.add_argument("--park", nargs="*", metavar="RUN_ID", default=None,
                        help="copy the checkpoints of unfinished runs (default: every one of the campaign) into "
                             "the --parked folder, so that the next campaign given that folder resumes them")
    return parser


def _parked_folder(flag: str | None) -> Path:
    """The ``--parked`` folder (default ``paper/parked/``); refused when it is a file."""
    parked = Path(flag).resolve() if flag else parking.parked_dir()
    if parked.exists() and not parked.is_dir():
        raise ValueError(f"--parked {parked} is a file; pass a folder (it is created when a run is parked)")
    return parked


def _check_named_runs(args: argparse.Namespace, runs: Sequence[PlannedRun]) -> None:
    """Refuse run ids given to ``--ship`` or ``--park`` that no entry of the campaign plans."""
    for flag, ids in (("--ship", args.ship), ("--park", args.park)):
        unknown = sorted(set(ids or ()) - {r.run_id for r in runs})
        if unknown:
            raise ValueError(f"{flag}: {', '.join(unknown)} is no run of the campaign (--dry-run lists them; "
                             "--file names another campaign file)")


def _print_dry_run(args: argparse.Namespace, entries: list[Entry], runs: list[PlannedRun],
                   results: Path, parked: Path) -> None:
    """``--dry-run``: every run with its state and the CPU hours left, then parked runs of no entry."""
    speeds = recorded_speeds([ResultsStore(paths.shipped_results_dir()), ResultsStore(results)])
    locations = "".join(f" --{name} {value}" for name, value in (("file", args.file), ("parked", args.parked))
                        if value)
    left = seconds_left(runs, speeds, probe=not args.no_probe)
    print(format_plan(entries, runs, left, results, args.workers, locations))
    if args.hours is not None:
        here = seconds_left_here(runs)
        starts = budget_starts(runs, here, args.workers, args.hours)
        names = ", ".join(f"{r.job.spec().label()} ({r.run_id}, ~{here[r.run_id][0] / 3600:.1f} h by "
                          f"{here[r.run_id][1]})" for r in starts) or "none"
        print(f"within --hours {args.hours:g} on {args.workers} workers these runs would start: {names}")
    planned = {r.run_id for r in runs}
    for rid in (rid for rid in parking.parked_ids(parked) if rid not in planned):
        print(f"parked but in no entry: {rid} (a run id of other code or another file; delete "
              f"{parked / rid}.pt and .json if no campaign needs it)")


def _park_stopped(args: argparse.Namespace, done: Sequence[dict[str, Any]], results: Path, parked: Path) -> None:
    """Park the runs that ``--stop-after`` stopped (their checkpoints into ``parked``), saying so."""
    stopped = {s["run_id"] for s in done if s.get("stopped")}
    if stopped:
        runs = [r for r in plan(load_campaign(args.file), results, parked=parked) if r.run_id in stopped]
        print("\n".join(park(runs, results, parked)) + f"\nparked in {parked}; the next campaign given "
              f"--parked {parked} resumes them", flush=True)


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper campaign``: train, list (``--dry-run``), ship (``--ship``) or park
    (``--park``); 0 on success, 1 when a run failed (:func:`_train_cli`), 2 (with the message) on a bad
    argument, campaign file or results folder."""
    parser = _parser()
    args = parser.parse_args(argv)
    for name in ("workers", "limit"):
        value = getattr(args, name)
        if value is not None and value < 1:
            parser.error(f"--{name} must be >= 1; got {value}")
    for flag, value in (("--hours", args.hours), ("--stop-after", args.stop_after)):
        if value is not None:
            try:
                check_hours(flag, value)
            except ValueError as err:
                parser.error(str(err))
    if args.hours is not None and args.stop_after is not None:
        parser.error("--hours starts only the runs that finish in time, --stop-after stops every run at the "
                     "limit; give one")
    if args.stop_after is not None and (args.dry_run or args.ship is not None or args.park is not None):
        parser.error("--stop-after is a limit for training; --dry-run, --ship and --park take none")
    if args.stop_after is not None and args.executor == "ray":
        parser.error(TIME_LIMITS_NOT_FOR_RAY)
    if args.hours is not None and args.no_probe:
        parser.error("--hours estimates each run by this machine's speed (its heartbeat, else a timed probe of "
                     "its class); drop --no-probe")
    if args.hours is not None and args.executor == "ray":
        parser.error(TIME_LIMITS_NOT_FOR_RAY)
    if args.hours is not None and (args.ship is not None or args.park is not None):
        parser.error("--hours is a budget for training (or --dry-run); --ship and --park take none")
    results = Path(args.results or paths.results_dir()).resolve()
    try:
        check_executor(args.executor, args.address)
        entries = load_campaign(args.file)
        parked = _parked_folder(args.parked)
        _check_results(args, results)
        runs = plan(entries, results, parked=parked)
        _check_named_runs(args, runs)
        if args.ship is not None:
            rids = args.ship or [r.run_id for r in runs if r.state == "finished"]
            if not ship(rids, results, parked=parked, say=lambda line: print(line, flush=True)):
                print("no finished run to ship")
        elif args.park is not None:
            lines = park([r for r in runs if not args.park or r.run_id in args.park], results, parked)
            print("\n".join(lines) + f"\nparked in {parked}" if lines
                  else "no unfinished run with a checkpoint to park")
        elif args.dry_run:
            _print_dry_run(args, entries, runs, results, parked)
        else:
            return _train_cli(args, entries, results, parked)
        return 0
    except (ValueError, FileNotFoundError, FileExistsError, MissingExtraError) as err:
        parser.exit(2, f"error: {err}\n")
    return 2


def _check_results(args: argparse.Namespace, results: Path) -> None:
    """Refuse, before any work, a ``--results`` that is a file, and for ``--ship`` and ``--park`` (which read
    it) one that does not exist (:func:`~curiosity_replay.experiments.status.check_results_folder`); training
    checks that it can write there (:meth:`~curiosity_replay.experiments.results.ResultsStore.check_writable`)."""
    if args.ship is None and args.park is None and not args.dry_run:
        ResultsStore(results).check_writable()
    elif args.ship is not None or args.park is not None or results.exists():
        check_results_folder(results)


def _train_cli(args: argparse.Namespace, entries: list[Entry], results: Path, parked: Path) -> int:
    """Training (no mode flag): :func:`train`, then the runs its time limit stopped parked, even after a run
    failed (:class:`~curiosity_paper.campaign_pool.CampaignError`: 1, with the message, else 0)."""
    budget = None if args.hours is None else Budget(args.hours)
    stop_at = None if args.stop_after is None else time.time() + 3600 * args.stop_after
    failure: CampaignError | None = None
    try:
        done = train(entries, results, workers=args.workers, executor=args.executor, address=args.address,
                     limit=args.limit, parked=parked, reload=lambda: load_campaign(args.file), budget=budget,
                     curiosity_thread=args.curiosity_thread, stop_at=stop_at)
    except CampaignError as err:
        done, failure = err.done, err
    _park_stopped(args, done, results, parked)
    print(f"{sum(not s.get('stopped') for s in done)} runs trained into {results}; ship them with --ship", flush=True)
    if failure is not None:
        print(f"error: {failure}", file=sys.stderr, flush=True)
        return 1
    return 0
