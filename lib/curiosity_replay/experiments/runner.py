"""One run = (env, setting, buffer, seed, profile): SAC on a non-stationary stream (SPEC §3.11).

Per env step t, the project's one training loop (:class:`~curiosity_replay.experiments.loop.TrainLoop`:
schedule, act, env step, curiosity score, store and curiosity feed, one SAC update and one curiosity step
once the buffer holds a batch), then every ``eval_interval`` steps: evaluate every test task and snapshot
the buffer composition.

Everything a figure needs is logged (SPEC §5.1) and written to the results store. Runs checkpoint at
the first episode boundary after every ``checkpoint_every`` steps (agent, buffer, curiosity, RNG
states and the logs so far); a killed run resumes from its checkpoint and ends bit-identical to an
uninterrupted one, because every random draw comes from a stream whose state is in the checkpoint and
evaluation episodes are seeded from (seed, evaluation index, task, episode) alone. A run given a deadline
(``stop_at``) checkpoints at the first episode boundary after it and raises :class:`RunStopped`: a run longer
than a session or a cluster job's time limit goes on in the next one and loses nothing.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
import warnings
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
import torch

from curiosity_replay import validation
from curiosity_replay.algos.buffers import BUFFER_NAMES, CURIOSITY_BUFFERS, ReplayBuffer, make_buffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.nn import use_deterministic_algorithms
from curiosity_replay.algos.sac import SAC, SACConfig, resolve_device
from curiosity_replay.experiments import checkpoint as ckpt
from curiosity_replay.experiments.config import RunConfig, load_config
from curiosity_replay.experiments.livelog import CSV_NAME, LiveLog
from curiosity_replay.experiments.loop import SAC_LOG_EVERY, LoopSettings, TrainLoop
from curiosity_replay.experiments.results import (
    ResultsStore,
    StoredRun,
    atomic_write_bytes,
    cpu_model,
    git_commit,
    provenance,
    remove_temporaries,
    run_id,
)
from curiosity_replay.experiments.status import PROGRESS_NAME, Heartbeat
from curiosity_replay.statecheck import check_bit_generator_state, check_int, check_real
from curiosity_replay.tasks.envs import make_env


class RunStopped(RuntimeError):
    """A run stopped at its deadline (``stop_at``), its checkpoint written at step ``step`` of ``total_steps``:
    running it again resumes there."""

    def __init__(self, run_id: str, step: int, total_steps: int) -> None:
        super().__init__(f"run {run_id} stopped at its deadline at step {step:,} of {total_steps:,}, with a "
                         "checkpoint; run it again to resume")
        self.run_id, self.step, self.total_steps = run_id, step, total_steps


def check_stop_at(stop_at: Any) -> float | None:
    """``stop_at`` if it is ``None`` or a finite wall-clock time in seconds since the epoch (``time.time()``)."""
    if stop_at is None:
        return None
    if isinstance(stop_at, bool) or not isinstance(stop_at, (int, float)) or not math.isfinite(stop_at):
        raise ValueError(f"stop_at must be a wall-clock time in seconds since the epoch (time.time() + seconds) or "
                         f"None; got {stop_at!r}")
    return float(stop_at)


#: Order of the child seed streams (SPEC §3.12).
STREAMS = ("torch", "actions", "train_env", "eval_envs", "buffer", "curiosity")


@dataclass(frozen=True)
class RunSpec:
    """What identifies a run besides its resolved configuration."""

    env: str
    setting: str
    buffer: str
    seed: int
    profile: str = "quick"
    overrides: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.buffer not in BUFFER_NAMES:
            raise ValueError(f"unknown buffer {self.buffer!r}; allowed: {', '.join(BUFFER_NAMES)}")
        validation.check_seed("seed", self.seed)

    def config(self) -> RunConfig:
        return load_config(self.env, self.setting, self.profile, dict(self.overrides) or None)

    def run_id(self) -> str:
        return run_id(self.config().to_dict(), self.buffer, int(self.seed))

    def label(self) -> str:
        return f"{self.env}/{self.setting}/{self.buffer}/seed{self.seed}/{self.profile}"


def seed_streams(seed: int) -> dict[str, np.random.SeedSequence]:
    """The six child streams of SPEC §3.12, in their fixed order."""
    return dict(zip(STREAMS, np.random.SeedSequence(seed).spawn(len(STREAMS))))


def stream_seed(seq: np.random.SeedSequence) -> int:
    """The int seed a run gives a generator from its child stream ``seq`` (torch, buffer, curiosity)."""
    return int(seq.generate_state(1)[0])


def env_seed(seq: np.random.SeedSequence, *extra: int) -> int:
    """A 31-bit int seed derived from ``seq`` and ``extra`` (for env construction and reset(seed=...) calls)."""
    return int(np.random.SeedSequence([*seq.generate_state(2), *extra]).generate_state(1)[0] & 0x7FFFFFFF)


# -------------------------------------------------------------------------------------------- logs
@dataclass
class RunLogs:
    """Everything logged during a run, as plain lists (checkpointed as plain data, tabled at the end)."""

    eval: list[tuple] = field(default_factory=list)          # step, eval_task, task_value, episode, return, success
    composition: list[tuple] = field(default_factory=list)   # step, part, is_fifo, task, count, mean_step, mean_cur
    sac: list[tuple] = field(default_factory=list)           # step, q1, q2, pi, alpha_loss, alpha, mean_q
    episodes: list[tuple] = field(default_factory=list)      # end_step, return, length, task
    curiosity: list[np.ndarray] = field(default_factory=list)  # per step: cur, then per-member/head errors
    curiosity_columns: list[str] = field(default_factory=list)

    def tables(self) -> dict[str, pd.DataFrame]:
        tables = {
            "eval": pd.DataFrame(self.eval, columns=["step", "eval_task", "task_value", "episode", "return",
                                                     "success"]),
            "composition": pd.DataFrame(self.composition, columns=["step", "part", "is_fifo", "task", "count",
                                                                   "mean_step", "mean_cur"]),
            "sac": pd.DataFrame(self.sac, columns=["step", "q1_loss", "q2_loss", "pi_loss", "alpha_loss", "alpha",
                                                   "mean_q"]),
            "episodes": pd.DataFrame(self.episodes, columns=["end_step", "return", "length", "task"]),
        }
        if self.curiosity:
            values = np.stack(self.curiosity)  # float64: the detector saw these exact values
            frame = pd.DataFrame(values, columns=self.curiosity_columns)
            frame.insert(0, "step", np.arange(len(frame), dtype=np.int64))
            tables["curiosity"] = frame
        return tables


# ---------------------------------------------------------------------------------------- the run
class Experiment:
    """A resumable run of SAC + one buffer on one non-stationary stream.

    ``device`` (``"cpu"`` or ``"cuda"``) is where SAC and the curiosity ensemble compute; buffers and
    envs stay on the host. It is recorded in ``run.json`` but is not part of the run id or the config
    hash: it changes the rounding of the arithmetic, not what the run is (CPU runs keep their ids).
    ``curiosity_thread`` steps the curiosity ensemble on a second thread during SAC's update
    (:mod:`~curiosity_replay.experiments.loop`): the same numbers, a second core busy; not part of the run id.
    """

    def __init__(self, spec: RunSpec, store: ResultsStore | None = None, device: str = "cpu",
                 curiosity_thread: bool = False) -> None:
        self.curiosity_thread = validation.check_bool("curiosity_thread", curiosity_thread)
        self.device = str(resolve_device(device))
        self.spec = spec
        self.cfg = spec.config()
        self.store = store or ResultsStore()
        self.rid = spec.run_id()
        self.schedule = self.cfg.schedule
        self.streams = seed_streams(int(spec.seed))
        self.needs_curiosity = spec.buffer in CURIOSITY_BUFFERS or self.cfg.curiosity.log_for_all
        self._build()

    # ------------------------------------------------------------------------------ construction
    def _build(self) -> None:
        cfg, s = self.cfg, self.streams
        # Nothing of the library draws from torch's global generator (SAC and the ensemble own theirs; a test
        # checks that a run leaves it untouched). It is seeded (SPEC §3.12) and checkpointed (``torch_rng``)
        # anyway so that torch code that does draw from it, such as a user's network initialised by torch's
        # defaults, repeats per seed and resumes bit-identically. Removing it would change no number of a
        # shipped run, but would change the checkpoint format and what SPEC §3.12 promises.
        torch.manual_seed(stream_seed(s["torch"]))
        self.env = make_env(self.spec.env, self.schedule.value(0), seed=env_seed(s["train_env"]),
                            task_id=self.schedule.task_id(0))
        obs_space, act_space = self.env.observation_space, self.env.action_space
        if not isinstance(act_space, gym.spaces.Box) or obs_space.shape is None:
            raise ValueError(f"{self.spec.env}: SAC needs Box observation and action spaces")
        self.obs_dim = int(np.prod(obs_space.shape))
        self.act_dim = int(np.prod(act_space.shape))
        self.action_rng = np.random.default_rng(s["actions"])
        self.agent = SAC(self.obs_dim, self.act_dim, SACConfig(**cfg.sac_kwargs(), device=self.device),
                         seed=s["torch"])
        self.buffer: ReplayBuffer = make_buffer(
            self.spec.buffer, obs_dim=self.obs_dim, act_dim=self.act_dim,
            seed=stream_seed(s["buffer"]), record_trace=True, **cfg.buffer_kwargs())
        self.ensemble: CuriosityEnsemble | None = None
        if self.needs_curiosity:
            cur = cfg.curiosity
            self.ensemble = CuriosityEnsemble(
                self.obs_dim, self.act_dim, members=cur.members, weights=tuple(cur.weights),
                fifo_capacity=cfg.curiosity_fifo_size, batch_size=cfg.batch_size,
                train_zero_weight_heads=cur.train_zero_weight_heads,
                seed=stream_seed(s["curiosity"]), device=self.device, fast=cfg.sac.update == "fast")
        settings = LoopSettings(warmup_steps=cfg.warmup_steps, batch_size=cfg.batch_size,
                                episode_steps=cfg.episode_steps, timeout_terminal=cfg.timeout_terminal,
                                curiosity_feed=cfg.curiosity.feed)
        #: The training loop; this class adds evaluation, snapshots, checkpoints and the store around it.
        self.loop = TrainLoop(self.env, self.agent, self.buffer, self.action_rng, settings, RunLogs(),
                              ensemble=self.ensemble, schedule=self.schedule, curiosity_thread=self.curiosity_thread)
        self.front_capacity = self.loop.front_capacity
        self.elapsed_s = 0.0
        #: One entry per process that trained a stretch of the run (see :meth:`_start_segment`).
        self.segments: list[dict[str, Any]] = []
        self.eval_envs: list[tuple[int, float, int, Any]] | None = None

    # --------------------------------------------------------------------------------- evaluation
    def _eval_envs(self) -> list[tuple[int, float, int, Any]]:
        """(task, value, episode, env) for every evaluation episode; built once per run."""
        if self.eval_envs is None:
            self.eval_envs = []
            for task, value in enumerate(self.schedule.test_values):
                for episode in range(self.cfg.eval_episodes):
                    seed = env_seed(self.streams["eval_envs"], task, episode)
                    env = make_env(self.spec.env, value, seed=seed, task_id=task)
                    self.eval_envs.append((task, float(value), episode, env))
        return self.eval_envs

    def evaluate(self, step: int) -> None:
        """``eval_episodes`` deterministic episodes per test task, all stepped together (SPEC §3.11).

        Each episode is reset with a seed derived from (run seed, evaluation index, task, episode), so an
        evaluation does not depend on the ones before it and a resumed run evaluates identically.
        Meta-World ignores ``reset(seed)`` (SPEC §4.3): its evaluation envs continue their own streams, which
        the checkpoint holds (:meth:`state_dict`).
        """
        envs = self._eval_envs()
        eval_index = step // self.cfg.eval_interval
        obs = np.stack([env.reset(seed=env_seed(self.streams["eval_envs"], eval_index, task, episode))[0]
                        for task, _, episode, env in envs]).astype(np.float32)
        returns = np.zeros(len(envs))
        success = np.zeros(len(envs), bool)
        alive = np.ones(len(envs), bool)
        for _ in range(self.cfg.episode_steps):
            idx = np.flatnonzero(alive)
            if not len(idx):
                break
            actions = self.agent.act(obs[idx], deterministic=True)
            for j, a in zip(idx, actions):
                o, r, term, trunc, info = envs[j][3].step(a)
                returns[j] += float(r)
                success[j] |= bool(info.get("success", 0.0))
                obs[j] = o
                alive[j] = not (term or trunc)
        for (task, value, episode, _), ret, ok in zip(envs, returns, success):
            self.logs.eval.append((step, task, value, episode, float(ret), bool(ok)))

    def snapshot(self, step: int) -> None:
        """Counts per task in every part of the buffer (SPEC §5.1 item 3)."""
        buf, store = self.buffer, self.buffer.storage
        fifo_parts = set(buf.fifo_parts())
        for part, slots in buf.part_slots().items():
            if not len(slots):
                continue
            tasks, counts = np.unique(store.task[slots], return_counts=True)
            mean_step = float(store.step[slots].mean())
            cur = store.curiosity[slots]
            mean_cur = float(np.nanmean(cur)) if np.isfinite(cur).any() else float("nan")
            for task, count in zip(tasks, counts):
                self.logs.composition.append((step, part, part in fifo_parts, int(task), int(count), mean_step,
                                              mean_cur))

    # ------------------------------------------------------------------------------------- a step
    @property
    def t(self) -> int:
        """The next env step (the loop's)."""
        return self.loop.t

    @property
    def n_updates(self) -> int:
        """SAC updates so far (the loop's)."""
        return self.loop.n_updates

    @property
    def logs(self) -> RunLogs:
        """Everything logged so far (the loop writes the step logs, this class the evaluations and snapshots)."""
        return self.loop.logs  # type: ignore[return-value]  # built as a RunLogs in _build and _restore

    def step(self) -> bool:
        """Run env step ``self.t`` through the loop, then evaluate and snapshot where due; return whether an
        episode ended with it."""
        ended = self.loop.step()
        t, cfg = self.loop.t, self.cfg
        if t % cfg.eval_interval == 0 or t == cfg.total_steps:
            self.evaluate(t)
        if t % cfg.eval_interval == 0 or t in self.snapshot_times or t == cfg.total_steps:
            self.snapshot(t)
        return ended

    @property
    def snapshot_times(self) -> frozenset[int]:
        return frozenset(int(s) for s in self.cfg.snapshot_times)

    # ------------------------------------------------------------------------------ checkpoints
    @property
    def checkpoint_path(self) -> Path:
        return self.store.checkpoint_file(self.rid)

    def state_dict(self) -> dict[str, Any]:
        """Everything a resume needs, as tensors, numpy arrays and plain data (no objects of this code)."""
        loop = self.loop
        return {
            "run_id": self.rid, "t": loop.t, "n_updates": loop.n_updates, "task_value": loop.task_value,
            "elapsed_s": self.elapsed_s, "segments": [dict(seg) for seg in self.segments],
            "agent": self.agent.state_dict(), "buffer": self.buffer.state_dict(),
            "ensemble": None if self.ensemble is None else self.ensemble.state_dict(),
            "delay": _pack_delay(loop.delay, self.obs_dim, self.act_dim),
            "logs": {f.name: getattr(loop.logs, f.name) for f in fields(RunLogs)},
            "action_rng": self.action_rng.bit_generator.state, "torch_rng": torch.get_rng_state(),
            "env_rngs": self.env.rng_states(),
            "eval_env_rngs": None if self.eval_envs is None else [e.rng_states() for *_, e in self.eval_envs],
        }

    def save_checkpoint(self) -> None:
        """Atomic write (temporary name + rename); only at an episode boundary, so no env state is needed.

        The file holds tensors and plain data only (:mod:`curiosity_replay.experiments.checkpoint`)."""
        assert self.loop.episode_over, "checkpoints are taken at episode boundaries"
        atomic_write_bytes(self.checkpoint_path, ckpt.dumps(self.state_dict()))

    def load_checkpoint(self) -> bool:
        """Resume from the checkpoint if there is a usable one; return whether it did.

        The file is read without executing anything (``torch.load(weights_only=True)``), then checked
        whole before this run resumes from it. One that is unreadable, of another run or inconsistent is
        renamed to ``checkpoint.pt.corrupt-<timestamp>`` with a one-line message, and the run restarts
        from step 0 (rebuilt from its seed, so the restart equals a fresh run).
        """
        path = self.checkpoint_path
        if not path.exists():
            return False
        try:
            state = ckpt.read(path, legacy_classes=(RunLogs,))
            if state.get("run_id") != self.rid:
                raise ckpt.CheckpointError(f"belongs to run {state.get('run_id')!r}, not {self.rid}")
            self._restore(state)
        except Exception as err:  # noqa: BLE001 - whatever is wrong with the file, the remedy is a fresh start
            aside = ckpt.move_aside(path)
            print(f"curiosity_replay: checkpoint {path} is unusable ({_one_line(err)}); moved it to {aside.name} "
                  f"and restarting run {self.rid} from step 0", file=sys.stderr, flush=True)
            self._build()  # nothing of the rejected state survives
            return False
        self._warn_if_threads_changed()
        return True

    def _warn_if_threads_changed(self) -> None:
        """Warn when the last stretch of this run trained with another torch thread count than this process
        has: a matrix product then sums in another order, so the resumed steps can differ in the last bits
        from an uninterrupted run (the command line and the campaign always use one thread)."""
        before = self.segments[-1].get("torch_threads") if self.segments else None
        now = torch.get_num_threads()
        if before is not None and before != now:
            warnings.warn(f"run {self.rid} trained to step {self.t} with {before} torch thread(s) and resumes "
                          f"with {now}: the resumed steps need not be bit-identical to an uninterrupted run; "
                          f"call torch.set_num_threads({before}) before resuming to keep them so",
                          RuntimeWarning, stacklevel=3)

    def _restore(self, state: dict[str, Any]) -> None:
        """Apply a checkpoint state; every part is validated before it is assigned (ValueError otherwise)."""
        # A restored state, so the state checks (entries named as such), not the argument checks.
        t = check_int("t", state.get("t"), 0, self.cfg.total_steps)  # t = total_steps: the run had finished
        n_updates = check_int("n_updates", state.get("n_updates"), 0)
        elapsed = check_real("elapsed_s", state.get("elapsed_s"))
        if elapsed < 0:
            raise ValueError(f"state entry 'elapsed_s' is {elapsed}; it must be >= 0")
        value = check_real("task_value", state.get("task_value"))  # the env's task values are floats
        logs = _logs_from_state(state.get("logs"))
        segments = _segments_from_state(state.get("segments"), t, float(elapsed))
        delay = _unpack_delay(state.get("delay"), self.obs_dim, self.act_dim)
        torch_rng = state.get("torch_rng")
        if not isinstance(torch_rng, torch.Tensor) or torch_rng.dtype != torch.uint8 \
                or torch_rng.shape != torch.get_rng_state().shape:
            raise ValueError("torch_rng is not a torch CPU generator state (a uint8 tensor)")
        check_bit_generator_state("action_rng", state.get("action_rng"))
        env_rngs, eval_rngs = _env_rngs_from_state(state, self.cfg.eval_episodes * len(self.schedule.test_values))
        if (state.get("ensemble") is None) != (self.ensemble is None):
            raise ValueError("the checkpoint's curiosity ensemble does not match this run's buffer")
        self.agent.load_state_dict(state["agent"])
        self.buffer.load_state_dict(state["buffer"])
        if self.ensemble is not None:
            self.ensemble.load_state_dict(state["ensemble"])
        loop = self.loop
        loop.t, loop.n_updates, loop.delay, loop.logs = t, n_updates, delay, logs
        self.elapsed_s, self.segments = float(elapsed), segments
        self.action_rng.bit_generator.state = state["action_rng"]
        torch.set_rng_state(torch_rng)
        if value != loop.task_value:
            self.env.set_task(value, task_id=self.schedule.task_id(max(t - 1, 0)))
            loop.task_value = value
        # Every env continues its own random stream from where the checkpoint left it (Meta-World's
        # evaluation envs draw their episodes' variations from theirs: it ignores reset(seed=...)).
        self.env.reset()
        self.env.set_rng_states(env_rngs)
        if eval_rngs is not None:
            for (*_, env), states in zip(self._eval_envs(), eval_rngs, strict=True):
                env.set_rng_states(states)
        loop.episode_over = True

    def _finish_checkpoints(self) -> None:
        """Remove the checkpoint and its folder (kept if something else, e.g. a moved-aside file, is in it)."""
        self.checkpoint_path.unlink(missing_ok=True)
        remove_temporaries(self.checkpoint_path.parent)
        with contextlib.suppress(OSError):
            self.checkpoint_path.parent.rmdir()

    # ----------------------------------------------------------------------------------- driver
    def run(self, checkpoint_every: int | None = None, progress: bool = True,
            on_locked: str = "wait", tensorboard: str | os.PathLike[str] | None = None,
            stop_at: float | None = None) -> StoredRun:
        """Run to the end (resuming from a checkpoint if there is one) and store the results.

        With ``stop_at`` (a ``time.time()`` deadline) a run still training then checkpoints at its next episode
        boundary and raises :class:`RunStopped`; running it again resumes there, bit-identically.

        The results folder is checked first (before any compute). While it trains, the run holds its lock
        file in the store, so a second process asked for the same run waits for it (``on_locked="wait"``,
        then loads its result) or raises :class:`~curiosity_replay.experiments.results.RunLockedError` (``"skip"``).
        The scalars stream to ``<run dir>/live.csv`` as they are logged, and to TensorBoard under
        ``tensorboard/<run id>`` when ``tensorboard`` is given
        (:mod:`~curiosity_replay.experiments.livelog`, output only).
        """
        stop_at = check_stop_at(stop_at)
        self.store.check_writable()
        if self.store.is_complete(self.rid):
            self.store.clear_leftovers(self.rid)
            return self.store.load(self.rid)
        with self.store.lock(self.rid, on_locked=on_locked):
            if self.store.is_complete(self.rid):  # another process finished it while this one waited
                self._finish_checkpoints()
                return self.store.load(self.rid)
            return self._train(checkpoint_every, progress, tensorboard, stop_at)

    def _train(self, checkpoint_every: int | None, progress: bool,
               tensorboard: str | os.PathLike[str] | None, stop_at: float | None) -> StoredRun:
        use_deterministic_algorithms()
        resumed = self.load_checkpoint()
        heartbeat = Heartbeat(self.store.run_dir(self.rid) / PROGRESS_NAME, self.rid, self.spec.label(),
                              self.cfg.total_steps, self.t, resumed)  # before the first evaluation (a minute)
        if not resumed:
            self.evaluate(0)
            self.snapshot(0)
        self._start_segment()
        live = self._live_log(tensorboard)
        live.open(self.logs, self.buffer, self.t, resumed)
        total = self.cfg.total_steps
        next_checkpoint = None
        if checkpoint_every:
            next_checkpoint = (self.t // checkpoint_every + 1) * checkpoint_every
        bar = _progress(total, self.t, self.spec.label(), progress)
        start = time.perf_counter()
        last_t, last_time = self.t, start
        try:
            while self.t < total:
                ended = self.step()
                live.sync(self.logs, self.buffer)
                due = ended and next_checkpoint is not None and self.t >= next_checkpoint
                stop = ended and stop_at is not None and time.time() >= stop_at
                if (due or stop) and self.t < total:
                    self.elapsed_s += time.perf_counter() - start
                    start = time.perf_counter()
                    self._close_segment()
                    self.save_checkpoint()
                    heartbeat.beat(self.t, checkpoint=True)
                    if stop:
                        break
                    next_checkpoint = (self.t // checkpoint_every + 1) * checkpoint_every  # type: ignore[operator]
                if self.t % 200 == 0:
                    heartbeat.beat(self.t)
                if bar is not None and (self.t % 200 == 0 or self.t == total):
                    now = time.perf_counter()
                    bar.update(self.t - last_t)
                    bar.set_postfix(task=self.schedule.task_id(self.t - 1),
                                    steps_s=f"{(self.t - last_t) / max(now - last_time, 1e-9):.0f}",
                                    **{f"R{k}": f"{v:.0f}" for k, v in sorted(live.latest_returns.items())})
                    last_t, last_time = self.t, now
        finally:
            self.loop.close()
            heartbeat.beat(self.t, force=True)
            if bar is not None:
                bar.close()
            live.close(*((self.logs, self.buffer) if self.t >= total else ()))
        if self.t < total:  # stopped at its deadline, the checkpoint written
            raise RunStopped(self.rid, self.t, total)
        self.elapsed_s += time.perf_counter() - start
        self._close_segment()
        stored = self._store()
        self._finish_checkpoints()
        return stored

    def _start_segment(self) -> None:
        """Open this process's entry in :attr:`segments`: the steps it trains, the commit and CPU it trains
        them with, its torch thread count and its wall time. A run resumed in another session, from another
        checkout or on another machine thus says which stretch came from where (bits can differ between
        CPUs and between thread counts)."""
        self.segments.append({"from_step": self.t, "to_step": self.t, "git_commit": git_commit(),
                              "cpu": cpu_model(), "torch_threads": torch.get_num_threads(), "wall_s": 0.0,
                              "elapsed_at_start": self.elapsed_s})

    def _close_segment(self) -> None:
        """Bring the open segment up to the current step and wall time (before a checkpoint and the store)."""
        seg = self.segments[-1]
        seg["to_step"], seg["wall_s"] = self.t, round(self.elapsed_s - seg["elapsed_at_start"], 3)

    def _live_log(self, tensorboard: str | os.PathLike[str] | None) -> LiveLog:
        """The run's live stream: ``<run dir>/live.csv``, and ``<tensorboard>/<run id>`` when asked for."""
        tb_dir = None if tensorboard is None else Path(tensorboard) / self.rid
        return LiveLog(self.store.run_dir(self.rid) / CSV_NAME, tb_dir, curiosity_every=SAC_LOG_EVERY,
                       with_success=self.spec.env == "metaworld")

    def _store(self) -> StoredRun:
        tables = self.logs.tables()
        buf = self.buffer
        if getattr(buf, "detector", None) is not None:
            trace = buf.detector_trace()  # type: ignore[attr-defined]
            tables["detector"] = pd.DataFrame({k: np.asarray(v) for k, v in trace.items()})
        if buf.places_boundaries:
            bounds = pd.DataFrame(buf.boundaries, columns=["offer_index", "step", "n_subreservoirs"])
            # The buffer acts on a boundary when the triggering transition leaves the front (SPEC §5.1 item 4).
            bounds.insert(2, "env_time", bounds["step"] + self.front_capacity)
            targets = getattr(buf, "boundary_targets", None)
            if targets is not None:  # task_similarity: the sub-reservoir each boundary's data went to
                bounds["subreservoir"] = np.asarray(targets, np.int64)
            tables["boundaries"] = bounds
        meta = {
            "env": self.spec.env, "setting": self.spec.setting, "buffer": self.spec.buffer,
            "seed": int(self.spec.seed), "profile": self.spec.profile, "overrides": dict(self.spec.overrides),
            "config": self.cfg.to_dict(), "config_hash": self.cfg.config_hash(),
            "wall_time_s": self.elapsed_s,
            # The commit this process started training from: its code was imported then, and the checkout's
            # HEAD may have moved since (a multi-hour run beside ongoing work).
            "provenance": {**provenance(self.segments[-1]["git_commit"] if self.segments else None),
                           "device": self.device,
                           "segments": [{k: v for k, v in seg.items() if k in SEGMENT_KEYS} for seg in self.segments]},
            "torch_threads": torch.get_num_threads(),
        }
        return self.store.save(self.rid, meta, tables)


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 240 else text[:237] + "..."


#: RunLogs list fields of tuples and their row lengths (RunLogs' column comments).
_LOG_ROWS = {"eval": 6, "composition": 7, "sac": 7, "episodes": 4}


#: What ``run.json``'s ``provenance.segments`` says per training process (``elapsed_at_start`` is internal).
SEGMENT_KEYS = ("from_step", "to_step", "git_commit", "cpu", "torch_threads", "wall_s")
#: Segment keys a checkpoint written before the thread count was recorded lacks.
_LATER_SEGMENT_KEYS = frozenset({"torch_threads"})


def _segments_from_state(saved: Any, t: int, elapsed_s: float) -> list[dict[str, Any]]:
    """The checkpoint's training segments, checked; a checkpoint of a version without them (``None``) gets
    one segment of unknown origin covering steps [0, t).

    Raises:
        ValueError: not a list of segments with the keys and types :meth:`Experiment._start_segment` writes.
    """
    if saved is None:
        return [{"from_step": 0, "to_step": t, "git_commit": "unknown", "cpu": "unknown",
                 "wall_s": round(elapsed_s, 3), "elapsed_at_start": 0.0}]
    keys = {*SEGMENT_KEYS, "elapsed_at_start"}
    if not isinstance(saved, list) or not all(isinstance(seg, dict) and set(seg) in (keys, keys - _LATER_SEGMENT_KEYS)
                                              for seg in saved):
        raise ValueError(f"segments must be a list of dicts with the keys {sorted(keys)}")
    for seg in saved:
        check_int("segments.to_step", seg["to_step"], check_int("segments.from_step", seg["from_step"], 0), t)
        if "torch_threads" in seg:
            check_int("segments.torch_threads", seg["torch_threads"], 1)
        check_real("segments.wall_s", seg["wall_s"])
        check_real("segments.elapsed_at_start", seg["elapsed_at_start"])
        if not isinstance(seg["git_commit"], str) or not isinstance(seg["cpu"], str):
            raise ValueError("segments.git_commit and segments.cpu must be strings")
    return [dict(seg) for seg in saved]


def _env_rngs_from_state(state: Mapping[str, Any], n_eval_envs: int
                         ) -> tuple[dict[str, Any], list[dict[str, Any]] | None]:
    """The checkpoint's random states of the training env (:meth:`NonStationaryEnv.rng_states`) and of the
    ``n_eval_envs`` evaluation envs (``None`` before the first evaluation), checked.

    A checkpoint of a version that held only the training env's active generator (``env_rng``) gives that
    one, as ``"env"``, and no evaluation states: Pendulum and the MuJoCo robots reseed every evaluation
    episode, so they resume bit-identically from it.

    Raises:
        ValueError: not dicts of numpy bit-generator states, or another number of evaluation envs.
    """
    if "env_rngs" not in state:
        check_bit_generator_state("env_rng", state.get("env_rng"))
        return {"env": state["env_rng"]}, None
    env_rngs, eval_rngs = _named_rng_states("env_rngs", state["env_rngs"]), state.get("eval_env_rngs")
    if eval_rngs is None:
        return env_rngs, None
    if not isinstance(eval_rngs, list) or len(eval_rngs) != n_eval_envs:
        raise ValueError(f"state entry 'eval_env_rngs' must list the {n_eval_envs} evaluation envs' states")
    return env_rngs, [_named_rng_states(f"eval_env_rngs[{i}]", one) for i, one in enumerate(eval_rngs)]


def _named_rng_states(path: str, saved: Any) -> dict[str, Any]:
    """One env's :meth:`NonStationaryEnv.rng_states`, checked: a non-empty dict of bit-generator states."""
    if not isinstance(saved, dict) or not saved:
        raise ValueError(f"state entry {path!r} must be a non-empty dict of bit-generator states")
    for name, one in saved.items():
        check_bit_generator_state(f"{path}.{name}", one)
    return dict(saved)


def _logs_from_state(saved: Any) -> RunLogs:
    """A RunLogs from a checkpoint's logs (a dict, or a RunLogs object of the first checkpoint format).

    Raises:
        ValueError: a field is missing, of the wrong type, or has rows of the wrong length.
    """
    if isinstance(saved, RunLogs):
        saved = dict(vars(saved))
    if not isinstance(saved, dict) or set(saved) != {f.name for f in fields(RunLogs)}:
        raise ValueError("logs must hold exactly the fields of RunLogs")
    for name, width in _LOG_ROWS.items():
        rows = saved[name]
        if not isinstance(rows, list) or not all(isinstance(r, tuple) and len(r) == width and
                                                 all(isinstance(v, (str, int, float)) for v in r) for r in rows):
            raise ValueError(f"logs.{name} must be a list of {width}-tuples of numbers")
    columns, rows = saved["curiosity_columns"], saved["curiosity"]
    if not isinstance(columns, list) or not all(isinstance(c, str) for c in columns):
        raise ValueError("logs.curiosity_columns must be a list of str")
    if not isinstance(rows, list) or not all(isinstance(r, np.ndarray) and r.dtype == np.float64 and
                                             r.shape == (len(columns),) for r in rows):
        raise ValueError(f"logs.curiosity must be a list of float64 arrays of shape ({len(columns)},)")
    return RunLogs(**{name: list(saved[name]) for name in saved})


def _pack_delay(delay: deque, obs_dim: int, act_dim: int) -> dict[str, np.ndarray]:
    """The curiosity delay line as four stacked arrays (one tensor each in the checkpoint, not one per row)."""
    obs, action, reward, next_obs = zip(*delay) if delay else ((), (), (), ())
    return {"obs": np.asarray(obs, np.float32).reshape(-1, obs_dim),
            "action": np.asarray(action, np.float32).reshape(-1, act_dim),
            "reward": np.asarray(reward, np.float64), "next_obs": np.asarray(next_obs, np.float32).reshape(-1, obs_dim)}


def _unpack_delay(saved: Any, obs_dim: int, act_dim: int) -> deque:
    """The delay line from :func:`_pack_delay`'s arrays or the first format's list of tuples (validated)."""
    if isinstance(saved, list):  # first format: (obs, action, reward, next_obs) tuples
        if not all(isinstance(r, tuple) and len(r) == 4 for r in saved):
            raise ValueError("delay must be a list of (obs, action, reward, next_obs) tuples")
        rows = saved
    elif isinstance(saved, dict) and set(saved) == {"obs", "action", "reward", "next_obs"}:
        n = len(saved["reward"]) if isinstance(saved["reward"], np.ndarray) else -1
        if n < 0 or not all(isinstance(v, np.ndarray) and len(v) == n for v in saved.values()):
            raise ValueError("delay arrays must all hold the same number of rows")
        rows = list(zip(saved["obs"], saved["action"], (float(r) for r in saved["reward"]), saved["next_obs"]))
    else:
        raise ValueError("delay must be a dict of obs/action/reward/next_obs arrays")
    shapes = ((obs_dim,), (act_dim,), None, (obs_dim,))
    for row in rows:
        for value, shape in zip(row, shapes):
            ok = (isinstance(value, float) and math.isfinite(value)) if shape is None else (
                isinstance(value, np.ndarray) and value.dtype == np.float32 and value.shape == shape
                and bool(np.isfinite(value).all()))
            if not ok:
                raise ValueError("delay rows must be finite float32 obs/action/next_obs arrays and a float reward")
    return deque(rows)


def _progress(total: int, initial: int, label: str, enabled: bool):
    if not enabled:
        return None
    from tqdm.auto import tqdm

    return tqdm(total=total, initial=initial, desc=label, unit="step", dynamic_ncols=True,
                disable=os.environ.get("CURIOSITY_REPLAY_NO_PROGRESS") == "1")


def run_experiment(env: str, setting: str, buffer: str, seed: int, profile: str = "quick", *,
                   results: str | os.PathLike[str] = "results", checkpoint_every: int | None = None,
                   overrides: dict[str, Any] | None = None, progress: bool = True,
                   threads: int = 1, device: str = "cpu", on_locked: str = "wait",
                   tensorboard: str | os.PathLike[str] | None = None,
                   curiosity_thread: bool = False, stop_at: float | None = None) -> StoredRun:
    """Run (or resume, or load if finished) one experiment and return its stored results.

    ``device``: ``"cpu"`` or ``"cuda"`` for SAC and the curiosity ensemble (not part of the run id).
    ``curiosity_thread``: step the curiosity ensemble on a second thread (the same numbers; see
    :class:`Experiment`).
    ``on_locked``: what to do when another process is training this run: ``wait`` for it, or ``skip``
    (raise :class:`~curiosity_replay.experiments.results.RunLockedError`).
    ``tensorboard``: also stream the scalars to TensorBoard there (output only: not part of the run id).
    ``stop_at``: a ``time.time()`` deadline; a run still training then checkpoints at its next episode boundary
    and raises :class:`RunStopped` (run it again to resume).
    """
    stop_at = check_stop_at(stop_at)
    seed = validation.check_seed("seed", seed)  # before the threads are set: refused, not truncated (0.5 -> 0)
    torch.set_num_threads(threads)
    spec = RunSpec(env, setting, buffer, seed, profile, tuple(sorted((overrides or {}).items())))
    experiment = Experiment(spec, ResultsStore(results), device=device, curiosity_thread=curiosity_thread)
    return experiment.run(checkpoint_every=checkpoint_every, progress=progress, on_locked=on_locked,
                          tensorboard=tensorboard, stop_at=stop_at)
