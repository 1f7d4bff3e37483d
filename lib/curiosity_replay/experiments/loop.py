"""The training loop: one env step of SAC with a replay buffer and, where asked, the curiosity ensemble.

Every learner of the project trains through :class:`TrainLoop`, so what is checked and what is timed is
what trains a shipped run:

- a run (:class:`~curiosity_replay.experiments.runner.Experiment`), which builds the loop from its
  configuration and adds evaluation, buffer snapshots, checkpoints and the results store around it;
- the learning check (:func:`~curiosity_replay.experiments.learning.learn_pendulum`), which adds its own
  evaluation and early stop;
- the learner benchmark (``benchmarks/learner.py``), which times the parts of a step through
  :attr:`TrainLoop.timer` (a :class:`PartTimer`).

One step, env step t (SPEC §3.11, §2 r, bb):

1. apply the schedule's task value for t (in place; Meta-World: from the next reset), where there is one,
2. act (uniform random for the first ``warmup_steps`` steps, then a policy sample), step the env,
3. score the transition's curiosity with the current ensemble (where there is one),
4. store it (and feed the curiosity FIFO, ``curiosity_feed``; SPEC §2 b),
5. once the buffer holds a batch: one SAC update (+ one step of every curiosity net), also during the
   warm-up; the losses are logged every :data:`SAC_LOG_EVERY` updates.

Every random draw comes from a stream the caller seeds: the action stream (``action_rng``), the env's, the
buffer's, SAC's and the ensemble's own generators.

With ``curiosity_thread`` the ensemble's step of 5. runs on a second thread while SAC updates. The two share
no tensor and no generator, and each torch operation computes what it computes on one thread, so the run is
bit-identical to the serial loop; it only keeps a second core busy. Worth it where a core would idle (one run
on a machine with more cores than runs); where every core trains a run of its own, the serial loop gives more
steps per second in all.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from curiosity_replay.algos.buffers import ReplayBuffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble, push_feed
from curiosity_replay.algos.sac import SAC
from curiosity_replay.tasks.envs import NonStationaryEnv
from curiosity_replay.validation import check_bool

#: SAC updates between two rows of the ``sac`` log (SPEC §5.1).
SAC_LOG_EVERY = 1000
#: The parts of a step that :class:`PartTimer` charges (``env`` includes the schedule, the reset and the
#: step's bookkeeping; ``buffer`` the add and the sample; ``curiosity`` the score, the feed and the ensemble step).
PARTS = ("env", "act", "buffer", "update", "curiosity")
#: The columns of the ``sac`` log, after its step.
SAC_LOSSES = ("q1_loss", "q2_loss", "pi_loss", "alpha_loss", "alpha", "mean_q")


class StepLogs(Protocol):
    """The logs a step appends to (``runner.RunLogs`` is one; its column comments give the rows)."""

    sac: list[tuple]
    episodes: list[tuple]
    curiosity: list[np.ndarray]
    curiosity_columns: list[str]


class TaskSchedule(Protocol):
    """The task value and ground-truth task id of every env step (``tasks.schedules.Schedule`` is one)."""

    def value(self, step: int) -> float: ...

    def task_id(self, step: int) -> int: ...


@dataclass(frozen=True)
class LoopSettings:
    """What a step needs of a run's configuration (SPEC §3.11).

    Attributes:
        warmup_steps: env steps with uniform-random actions before the policy acts.
        batch_size: the SAC batch; updates start once the buffer holds this many transitions.
        episode_steps: episodes are truncated after this many steps (a profile may cut them shorter than
            the env's own limit).
        timeout_terminal: a truncation is stored as terminal (SPEC §2 bb).
        curiosity_feed: what enters the curiosity FIFO, ``"new"`` or ``"evicted"`` (SPEC §2 b).
    """

    warmup_steps: int
    batch_size: int
    episode_steps: int
    timeout_terminal: bool = False
    curiosity_feed: str = "new"


class PartTimer:
    """Wall seconds per part of a step: :meth:`start` opens a step, each :meth:`lap` charges the time since
    the previous mark to a part.

    On a GPU, work queued without a wait is charged to the part that next waits for the device.
    """

    def __init__(self, parts: Sequence[str] = PARTS, clock: Callable[[], float] = time.perf_counter) -> None:
        #: Seconds charged to each part so far.
        self.seconds = dict.fromkeys(parts, 0.0)
        self._clock = clock
        self._last = clock()

    def start(self) -> None:
        """Open a step: the time before it is charged to no part."""
        self._last = self._clock()

    def lap(self, part: str) -> None:
        """Charge the time since the previous mark to ``part``."""
        now = self._clock()
        self.seconds[part] += now - self._last
        self._last = now


class TrainLoop:
    """SAC trained on one env stream, one env step per :meth:`step` (the module docstring's steps).

    The loop holds the stream's state between steps: the step index :attr:`t`, the update count, the open
    episode, the task value applied and the curiosity delay line. A caller that resumes sets them back
    (``Experiment`` does, from its checkpoint).

    Args:
        env: the training env (its own random stream continues from how the caller seeded it).
        agent: the SAC learner.
        buffer: the replay buffer.
        action_rng: the stream of the warm-up's uniform actions.
        settings: warm-up, batch, episode length, timeout handling and curiosity feed.
        logs: where the SAC losses, the finished episodes and the curiosity trace go.
        ensemble: the curiosity ensemble that scores every transition and trains with SAC, or None.
        schedule: the task of every step, or None for a stationary env (task id 0).
        curiosity_thread: step the ensemble on a second thread during SAC's update (the module docstring);
            :meth:`close` ends that thread.
    """

    def __init__(self, env: NonStationaryEnv, agent: SAC, buffer: ReplayBuffer, action_rng: np.random.Generator,
                 settings: LoopSettings, logs: StepLogs, *, ensemble: CuriosityEnsemble | None = None,
                 schedule: TaskSchedule | None = None, curiosity_thread: bool = False) -> None:
        self.env, self.agent, self.buffer, self.action_rng = env, agent, buffer, action_rng
        self.settings, self.logs, self.ensemble, self.schedule = settings, logs, ensemble, schedule
        check_bool("curiosity_thread", curiosity_thread)
        self._curiosity_pool = (ThreadPoolExecutor(1, thread_name_prefix="curiosity")
                                if curiosity_thread and ensemble is not None else None)
        space = env.action_space
        self.act_low = np.asarray(space.low, np.float64)  # type: ignore[attr-defined]
        self.act_high = np.asarray(space.high, np.float64)  # type: ignore[attr-defined]
        #: Rows of the buffer's FIFO front: the length of the delay line of ``curiosity_feed="evicted"``.
        self.front_capacity = int(getattr(buffer, "front_capacity", 0))
        self.delay: deque[tuple[np.ndarray, np.ndarray, float, np.ndarray]] = deque()
        self.t = 0
        self.n_updates = 0
        self.obs: np.ndarray | None = None
        self.episode_over = True
        self.episode_return = 0.0
        self.episode_length = 0
        self.task_value: Any = env.task_value if schedule is None else schedule.value(0)
        #: A :class:`PartTimer` that times every part of a step, or None (then a step only checks that it is None).
        self.timer: PartTimer | None = None

    def _apply_schedule(self, t: int) -> None:
        assert self.schedule is not None
        value = self.schedule.value(t)
        if value != self.task_value:
            self.env.set_task(value, task_id=self.schedule.task_id(t))
            self.task_value = value

    def _curiosity(self, obs: np.ndarray, action: np.ndarray, reward: float, next_obs: np.ndarray) -> float | None:
        """The transition's curiosity (SPEC §3.5), its details appended to the ``curiosity`` log; None
        without an ensemble."""
        if self.ensemble is None:
            return None
        score = self.ensemble.score_details(obs[None], action[None], np.array([reward], np.float32),
                                            next_obs[None])
        if not self.logs.curiosity_columns:
            self.logs.curiosity_columns = ["curiosity"] + [
                f"{head}_{i}" for head, err in score.errors.items() for i in range(err.shape[0])]
        row = [score.curiosity[0]] + [e for err in score.errors.values() for e in err[:, 0]]
        self.logs.curiosity.append(np.array(row))
        return float(score.curiosity[0])

    def step(self) -> bool:
        """Run env step :attr:`t` (the module docstring's steps); return whether an episode ended with it.

        Without a :attr:`timer`, timing costs one ``is None`` check per part.
        """
        t, s, timer = self.t, self.settings, self.timer
        if timer is not None:
            timer.start()
        if self.schedule is not None:
            self._apply_schedule(t)
        if self.episode_over:
            self.obs = self.env.reset()[0]
            self.episode_over, self.episode_return, self.episode_length = False, 0.0, 0
        obs = np.asarray(self.obs, np.float32)
        if timer is not None:
            timer.lap("env")
        if t < s.warmup_steps:
            action = self.action_rng.uniform(self.act_low, self.act_high).astype(np.float32)
        else:
            action = self.agent.act(obs)
        if timer is not None:
            timer.lap("act")
        next_obs, reward, term, trunc, _ = self.env.step(action)
        # A profile may cut episodes shorter than the env's own limit (smoke runs); that is a truncation.
        trunc = bool(trunc) or self.env.elapsed_steps >= s.episode_steps
        next_obs = np.asarray(next_obs, np.float32)
        reward = float(reward)
        done_mask = bool(term) or (bool(trunc) and s.timeout_terminal)
        task = 0 if self.schedule is None else self.schedule.task_id(t)
        if timer is not None:
            timer.lap("env")
        cur = self._curiosity(obs, action, reward, next_obs)
        if timer is not None:
            timer.lap("curiosity")
        self.buffer.add(obs, action, reward, next_obs, done_mask, task=task, step=t, curiosity=cur,
                        param=float(self.task_value))
        if timer is not None:
            timer.lap("buffer")
        if self.ensemble is not None:
            push_feed(self.ensemble, (obs, action, reward, next_obs), feed=s.curiosity_feed,
                      front_capacity=self.front_capacity, delay=self.delay)
        if timer is not None:
            timer.lap("curiosity")
        if len(self.buffer) >= s.batch_size:
            self._update(t, timer)
        self.obs = next_obs
        self.episode_return += reward
        self.episode_length += 1
        ended = bool(term or trunc)
        if ended:
            self.logs.episodes.append((t + 1, self.episode_return, self.episode_length, task))
            self.episode_over = True
        self.t = t + 1
        if timer is not None:
            timer.lap("env")
        return ended

    def _update(self, t: int, timer: PartTimer | None) -> None:
        """One SAC update on a sampled batch and one step of every curiosity net (SPEC §2 r); with the
        curiosity thread, the ensemble's step overlaps SAC's (``curiosity`` then times only the wait for it)."""
        batch = self.buffer.sample(self.settings.batch_size)
        if timer is not None:
            timer.lap("buffer")
        pending: Future | None = None
        if self._curiosity_pool is not None:
            pending = self._curiosity_pool.submit(self.ensemble.update)  # type: ignore[union-attr]
        losses = self.agent.update(batch)
        if timer is not None:
            timer.lap("update")
        if pending is not None:
            pending.result()  # re-raises the ensemble's error here
        elif self.ensemble is not None:
            self.ensemble.update()
        if timer is not None:
            timer.lap("curiosity")
        self.n_updates += 1
        if self.n_updates % SAC_LOG_EVERY == 0:
            self.logs.sac.append((t + 1, *(float(losses[k]) for k in SAC_LOSSES)))

    def close(self) -> None:
        """End the curiosity thread, if there is one (the loop then steps the ensemble serially)."""
        if self._curiosity_pool is not None:
            self._curiosity_pool.shutdown()
            self._curiosity_pool = None
