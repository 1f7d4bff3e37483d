"""Many runs: a grid of (env, setting, buffer, seed, profile) on a local process pool or a Ray cluster.

Finished runs are skipped (their results are already in the store); an unfinished one resumes from
its checkpoint. Each worker runs one experiment at a time with one torch thread: on a 2-core machine two
single-threaded runs side by side beat one run with two threads.
"""

from __future__ import annotations

import contextlib
import functools
import importlib.util
import multiprocessing
import os
import re
import sys
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from curiosity_replay.algos.buffers import BUFFER_NAMES, PAPER_BUFFERS
from curiosity_replay.algos.nn import resolve_device
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, RunLockedError, run_id
from curiosity_replay.experiments.runner import RunSpec, RunStopped, run_experiment
from curiosity_replay.experiments.status import HEARTBEAT_S, training_note
from curiosity_replay.extras import missing_extra
from curiosity_replay.validation import MAX_SEED, check_bool, check_choice, check_int, check_seed

EXECUTORS = ("local", "ray")
#: Bound of a seed spec: a sweep of more runs than this is a typo (0-100000). The largest seed, MAX_SEED, is
#: validation's (one bound for run, sweep and RunSpec); it stays importable from here.
MAX_SEEDS = 10_000
#: Seconds between two refreshes of the sweep bar's note on the runs in training.
WATCH_S = HEARTBEAT_S / 2
#: Exit status of a training worker that stops because the sweep that started it is gone (sysexits'
#: EX_TEMPFAIL: the run is not lost, a later sweep resumes it).
ORPHAN_EXIT_CODE = 75


def parse_seeds(text: str) -> list[int]:
    """``"0-7"`` -> [0..7], ``"0,2,5"`` -> [0, 2, 5], ``"3"`` -> [3]; ranges are inclusive.

    Raises:
        ValueError: a malformed item, a negative seed, a descending range such as ``3-1``, a seed above
            :data:`MAX_SEED`, or more than :data:`MAX_SEEDS` seeds (checked before the list is built).
    """
    seeds: list[int] = []
    for item in str(text).split(","):
        item = item.strip()
        match = re.fullmatch(r"(\d{1,20})(?:-(\d{1,20}))?", item)
        if not match:
            raise ValueError(f"bad seed spec {item!r} in {text!r}; use e.g. '0-7', '0,2,5' or '3' (seeds >= 0)")
        lo = int(match.group(1))
        hi = int(match.group(2)) if match.group(2) is not None else lo
        if hi < lo:
            raise ValueError(f"seed range {item!r} runs backwards; write it low-high, e.g. '{hi}-{lo}'")
        if hi > MAX_SEED:
            raise ValueError(f"seed {hi} in {text!r} is above the largest seed {MAX_SEED} (seeds are 32-bit)")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise ValueError(f"seed spec {text!r} asks for more than {MAX_SEEDS} seeds ({len(seeds) + hi - lo + 1} "
                             "so far); split the sweep or check the range")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seed spec {text!r} lists a seed twice")
    return seeds


def parse_buffers(text: str | Sequence[str]) -> list[str]:
    """``"all"`` -> the paper's five buffers; otherwise a comma-separated list of buffer names, each kept
    once (``fifo,fifo`` is one buffer, not the same run twice).

    Raises:
        ValueError: an unknown name, an empty list, or ``all`` combined with other names.
    """
    names = [n.strip() for n in (text.split(",") if isinstance(text, str) else text) if n.strip()]
    if names == ["all"]:
        return list(PAPER_BUFFERS)
    if "all" in names:
        raise ValueError(f"'all' stands for the paper's five buffers ({', '.join(PAPER_BUFFERS)}) and cannot be "
                         f"combined with other names; got {','.join(names)}: pass 'all' alone or list the buffers")
    unknown = [n for n in names if n not in BUFFER_NAMES]
    if unknown or not names:
        raise ValueError(f"unknown buffer(s) {unknown or names}; allowed: all, {', '.join(BUFFER_NAMES)}")
    return list(dict.fromkeys(names))


#: ``--curiosity-thread`` of run, sweep and the campaign.
CURIOSITY_THREAD_HELP = ("step the curiosity ensemble (hrbts, hcb, hcb_ts) on a second thread during SAC's update: "
                         "the same numbers, about 1.4x the steps/s where a core would idle (one run per two cores); "
                         "not part of the run id")


@dataclass(frozen=True)
class Job:
    """One run of a sweep, as sent to a worker (plain data, so it pickles to any executor)."""

    env: str
    setting: str
    buffer: str
    seed: int
    profile: str
    results: str
    checkpoint_every: int | None
    overrides: tuple[tuple[str, Any], ...] = ()
    device: str = "cpu"  # SAC and curiosity; workers on one GPU each open their own CUDA context
    tensorboard: str | None = None  # output only, not part of the run id
    curiosity_thread: bool = False  # the curiosity ensemble on a second thread: the same numbers, not in the run id
    stop_at: float | None = None  # a time.time() deadline: the run checkpoints and stops there (RunStopped)

    def spec(self) -> RunSpec:
        return RunSpec(self.env, self.setting, self.buffer, self.seed, self.profile, self.overrides)


#: The variables a run's progress bar reads, set for the run and restored after it (:func:`_progress_env`).
_PROGRESS_VARS = ("TQDM_MININTERVAL", "CURIOSITY_REPLAY_NO_PROGRESS")


@contextlib.contextmanager
def _progress_env(progress: bool) -> Iterator[None]:
    """The environment of one run: with ``progress`` its bar redraws at most every 2 s (a 2-core machine
    must not spend its time drawing); without, the run's own bars stay off (they read the variable when the
    run starts, not on import). Restored afterwards, so one process can run jobs of both kinds."""
    saved = {k: os.environ.get(k) for k in _PROGRESS_VARS}
    if progress:
        os.environ.setdefault("TQDM_MININTERVAL", "2")
        os.environ.pop("CURIOSITY_REPLAY_NO_PROGRESS", None)  # a sweep in this process may have set it
    else:
        os.environ.setdefault("CURIOSITY_REPLAY_NO_PROGRESS", "1")
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def run_job(job: Job, on_locked: str = "wait", progress: bool = False) -> dict[str, Any]:
    """Worker entry point: run (or resume) one job with one torch thread; return a summary.

    The summary holds ``run_id``, ``label``, ``wall_s`` (this call) and ``run_wall_s`` (the stored run's).
    With ``on_locked="skip"``, a run that another process is training is not waited for: the summary
    says ``"locked": True`` (and holds the ``job``), and the sweep comes back to it after its other jobs.
    With ``progress`` the run draws its bar (env steps, steps/s, time left, latest evaluation returns) on
    the terminal, on the line :func:`worker_pool` gave its worker. A job with a ``stop_at`` deadline that
    stops before its end (:class:`~curiosity_replay.experiments.runner.RunStopped`, its checkpoint written)
    gives ``"stopped": True`` and the ``step`` it stopped at."""
    start = time.perf_counter()
    with _progress_env(progress):
        try:
            stored = run_experiment(job.env, job.setting, job.buffer, job.seed, job.profile, results=job.results,
                                    checkpoint_every=job.checkpoint_every, overrides=dict(job.overrides) or None,
                                    progress=progress, threads=1, device=job.device, on_locked=on_locked,
                                    tensorboard=job.tensorboard, curiosity_thread=job.curiosity_thread,
                                    stop_at=job.stop_at)
        except RunLockedError:
            return {"job": job, "label": job.spec().label(), "locked": True, "wall_s": 0.0, "run_wall_s": 0.0}
        except RunStopped as stop:
            return {"run_id": stop.run_id, "label": job.spec().label(), "stopped": True, "step": stop.step,
                    "total_steps": stop.total_steps, "wall_s": time.perf_counter() - start}
    return {"run_id": stored.run_id, "label": job.spec().label(), "wall_s": time.perf_counter() - start,
            "run_wall_s": stored.meta["wall_time_s"]}


def _skip_locked(job: Job) -> dict[str, Any]:
    return run_job(job, on_locked="skip")


def _init_worker(slots: Any) -> None:
    """Set up one training worker: it ends with the sweep that started it (:func:`_end_with_parent`); given
    ``slots``, it draws its runs' progress bars on a terminal line of its own (tqdm reads TQDM_* defaults)."""
    _end_with_parent()
    if slots is not None:
        os.environ["TQDM_POSITION"] = str(slots.get())
        os.environ.pop("CURIOSITY_REPLAY_NO_PROGRESS", None)


def _end_with_parent() -> None:
    """Exit this worker process as soon as the process that started it has exited.

    A pool's worker outlives a sweep ended by SIGTERM or SIGKILL (no ``finally`` runs there) and would train
    its run to the end, hours later, holding the run's lock, so that the next sweep skips that run as one in
    training. Exiting the way kill -9 does is safe: the run resumes from its last checkpoint.
    """
    parent = multiprocessing.parent_process()
    if parent is None:
        return

    def exit_when_parent_exits() -> None:
        parent.join()  # returns once the parent's end of the spawn pipe closes, i.e. when it exits
        print(f"training worker {os.getpid()}: the sweep that started it exited; stopping (its run resumes from "
              "its last checkpoint)", file=sys.stderr, flush=True)
        os._exit(ORPHAN_EXIT_CODE)

    threading.Thread(target=exit_when_parent_exits, name="end-with-parent", daemon=True).start()


def worker_pool(workers: int, progress: bool = False) -> ProcessPoolExecutor:
    """A pool of ``workers`` training processes, each ending with this process; with ``progress``, each draws
    its runs' progress bars on a terminal line of its own."""
    ctx = multiprocessing.get_context("spawn")  # not fork: torch and MuJoCo do not survive a fork
    slots = None
    if progress:
        slots = ctx.Queue()
        for i in range(workers):
            slots.put(i)
    return ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker, initargs=(slots,))


def run_jobs(jobs: Sequence[Job], workers: int, *, on_locked: str = "skip",
             progress: bool = False) -> Iterator[dict[str, Any]]:
    """Run ``jobs`` on this machine, ``workers`` at a time (in this process when one), and yield each job's
    :func:`run_job` summary as it finishes: the one local executor of the sweep, the campaign and the
    artifact's training of missing runs.

    On a failure (or Ctrl-C) the queued runs are dropped instead of finished first; finished runs are stored
    and running ones keep their checkpoints, so the next call picks up from there.
    """
    if workers == 1 or len(jobs) <= 1:
        for job in jobs:
            yield run_job(job, on_locked, progress)
        return
    pool = worker_pool(workers, progress)
    try:
        pending: set[Future] = {pool.submit(run_job, job, on_locked, progress) for job in jobs}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in finished:
                yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def make_jobs(env: str, setting: str, buffers: Iterable[str], seeds: Iterable[int], profile: str,
              results: str | os.PathLike[str], checkpoint_every: int | None = None,
              overrides: dict[str, Any] | None = None, device: str = "cpu",
              tensorboard: str | os.PathLike[str] | None = None, curiosity_thread: bool = False) -> list[Job]:
    """The grid, validated up front (unknown env/setting/profile/device fail here, before any work starts);
    a (buffer, seed) listed twice becomes one job; ``curiosity_thread`` gives each curiosity run's ensemble a
    second thread (:class:`~curiosity_replay.experiments.loop.TrainLoop`). Seeds are ints >= 0 (numpy ints
    too); a float or a bool is refused, not truncated (``int(1.9)`` would make it seed 1, a duplicate that then
    disappears)."""
    resolve_device(device)  # e.g. cuda without a GPU: one clear error now, not one per worker
    check_bool("curiosity_thread", curiosity_thread)
    root = str(Path(results).resolve())  # absolute: Ray workers do not share the driver's cwd
    seeds = [check_seed("seed", s) for s in seeds]  # once: may be an iterator
    pairs = dict.fromkeys((b, s) for b in buffers for s in seeds)
    jobs = [Job(env, setting, b, s, profile, root, checkpoint_every, tuple(sorted((overrides or {}).items())),
                device, None if tensorboard is None else str(Path(tensorboard).resolve()), curiosity_thread)
            for b, s in pairs]
    if jobs:
        jobs[0].spec().config()  # raises a ValueError naming what is allowed
    return jobs


def job_run_id(job: Job) -> str:
    """``job.spec().run_id()``, resolving each (env, setting, profile, overrides) configuration once: a grid
    of thousands of seeds differs only in (buffer, seed), and loading the config is the slow part."""
    try:
        hash(job.overrides)
    except TypeError:  # an override holds a list: not cacheable, resolve it for this job
        return job.spec().run_id()
    return run_id(_config_dict(job.env, job.setting, job.profile, job.overrides), job.buffer, int(job.seed))


@functools.lru_cache(maxsize=64)
def _config_dict(env: str, setting: str, profile: str, overrides: tuple[tuple[str, Any], ...]) -> dict[str, Any]:
    return load_config(env, setting, profile, dict(overrides) or None).to_dict()


def check_executor(executor: str, address: str | None) -> None:
    """Refuse, before any work, an unknown executor, an ``address`` without ``executor="ray"`` (it names a Ray
    cluster, which the local executor would ignore) and the ``ray`` executor without Ray installed."""
    check_choice("executor", executor, EXECUTORS)
    if address is not None and executor != "ray":
        raise ValueError(f"address {address!r} names a Ray cluster, but the executor is {executor!r}; add "
                         "--executor ray (executor='ray') to send the runs there, or drop --address")
    if executor == "ray" and importlib.util.find_spec("ray") is None:
        raise missing_extra("ray", "the ray executor")


def run_sweep(jobs: Sequence[Job], workers: int = 2, executor: str = "local", address: str | None = None,
              progress: bool = True) -> list[dict[str, Any]]:
    """Run every job that is not finished yet; return one summary per job (skipped ones included)."""
    check_executor(executor, address)
    check_int("workers", workers, 1)
    todo, done = [], []
    for root in dict.fromkeys(job.results for job in jobs):
        ResultsStore(root).check_writable()  # before any compute: a bad --results fails here, not after training
    seen = set()
    for job in jobs:
        rid = job_run_id(job)
        if (job.results, rid) in seen:  # the same run twice would be trained once and then fail to store
            continue
        seen.add((job.results, rid))
        if ResultsStore(job.results).is_complete(rid):
            ResultsStore(job.results).clear_leftovers(rid)  # of a process killed just after storing it
            done.append({"run_id": rid, "label": job.spec().label(), "skipped": True})
        else:
            todo.append(job)
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(jobs), initial=len(done), desc=f"sweep ({executor})", unit="run")
    note = TrainingNote(bar, todo)
    try:
        runner = _run_ray if executor == "ray" else _run_local
        # First pass: runs another process is training are put off, so this sweep goes on with the rest;
        # second pass: wait for each of those (then load its result, or resume it if its trainer died).
        later = []
        for summary in runner(todo, workers, address):
            if summary.get("locked"):
                later.append(summary["job"])
                continue
            done.append(summary)
            note.finished(summary)
        for job in later:
            summary = run_job(job, on_locked="wait")
            done.append(summary)
            note.finished(summary)
    finally:
        note.close()
        if bar is not None:
            bar.close()
    return done


class TrainingNote:
    """Keeps a sweep bar's note (its postfix) on the runs in training, from their heartbeats
    (:mod:`~curiosity_replay.experiments.status`): e.g. ``hrbts/seed1 57% 23 steps/s, 33 min left``.

    The bar itself counts finished runs, which for paper-length runs moves once every hour or two. A
    daemon thread rereads the heartbeats every :data:`WATCH_S` seconds; a failure to read one never
    stops the sweep. With ``bar=None`` (no progress shown) it does nothing.
    """

    def __init__(self, bar: Any, jobs: Sequence[Job], every: float = WATCH_S) -> None:
        self.bar, self.every = bar, every
        self.pending = {job_run_id(job): job for job in jobs} if bar is not None else {}
        self.lock = threading.Lock()
        self.stop = threading.Event()
        self.thread = None
        if self.pending:
            self.thread = threading.Thread(target=self._loop, name="sweep-training-note", daemon=True)
            self.thread.start()

    def text(self) -> str:
        with self.lock:
            pending = list(self.pending.items())
        notes = [training_note(ResultsStore(job.results), rid, f"{job.buffer}/seed{job.seed}") for rid, job in pending]
        return "; ".join(n for n in notes if n)

    def finished(self, summary: dict[str, Any]) -> None:
        """A run came back: count it on the bar and leave a line saying how long it took (or, for a job that
        stopped at its ``stop_at``, where it stopped)."""
        with self.lock:
            self.pending.pop(summary.get("run_id", ""), None)
        if self.bar is not None:
            self.bar.update(1)
            what = (f"stopped at step {summary['step']:,}, with a checkpoint" if summary.get("stopped")
                    else f"done in {summary['run_wall_s']:.0f} s")
            self.bar.write(f"{summary['label']}: {what}", file=sys.stderr)

    def _loop(self) -> None:
        while not self.stop.wait(self.every):
            with contextlib.suppress(Exception):  # a progress note must never stop hours of runs
                self.bar.set_postfix_str(self.text())

    def close(self) -> None:
        self.stop.set()
        if self.thread is not None:
            self.thread.join()


def _run_local(jobs: Sequence[Job], workers: int, address: str | None) -> Iterator[dict[str, Any]]:
    return run_jobs(jobs, workers)


def _run_ray(jobs: Sequence[Job], workers: int, address: str | None):
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_skip_locked)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                yield ray.get(ref)
    finally:
        if started_here:
            ray.shutdown()
