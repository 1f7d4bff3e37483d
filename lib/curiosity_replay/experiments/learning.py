"""The learning check: SAC learns stationary Pendulum (SPEC §3.10, §3.11 and §4.7; no task changes).

:func:`learn_pendulum` trains through the runs' own training loop
(:class:`~curiosity_replay.experiments.loop.TrainLoop`: warm-up, act, store, one update per env step once
the buffer holds a batch) with the library's :class:`~curiosity_replay.algos.sac.SAC`, its ``fifo`` replay
buffer, the pendulum of :func:`~curiosity_replay.tasks.envs.make_env` at one fixed length (no schedule) and
the six seed streams of SPEC §3.12 (uniform warm-up actions from the ``actions`` stream, the buffer seeded
from the ``buffer`` stream). What it adds around the loop is its own: evaluation envs that continue their
streams, and a stop at the first evaluation that reaches a threshold. A run
(:class:`~curiosity_replay.experiments.runner.Experiment`) is not used, since it needs a configured
non-stationary stream and writes a results store.

``tests/test_learning.py`` (threshold −250 within 15 000 env steps for 3 of 4 seeds) and
``paper/checks/gpu.sh`` (the same check on a GPU) call it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.sac import SAC, SACConfig
from curiosity_replay.experiments.loop import LoopSettings, TrainLoop
from curiosity_replay.experiments.runner import RunLogs, seed_streams, stream_seed
from curiosity_replay.tasks.envs import NonStationaryEnv, make_env
from curiosity_replay.validation import check_int, check_real

#: Replay capacity of the check (the paper's Pendulum FIFO, SPEC §3.11).
REPLAY_CAPACITY = 20_000
#: Uniform-random env steps before the policy acts (SPEC §3.11).
WARMUP_STEPS = 1024


def evaluate(sac: SAC, envs: Sequence[NonStationaryEnv]) -> np.ndarray:
    """Undiscounted return of one deterministic episode per env, all envs stepped in lockstep (SPEC §2 q).

    Each env is reset without a seed, so it continues its own random stream (seeded at construction).

    Returns:
        (len(envs),) float64 returns.
    """
    obs = np.stack([env.reset()[0] for env in envs]).astype(np.float32)
    returns = np.zeros(len(envs))
    alive = np.ones(len(envs), bool)
    while alive.any():
        idx = np.flatnonzero(alive)
        actions = sac.act(obs[idx], deterministic=True)
        for j, action in zip(idx, actions):
            obs[j], reward, terminated, truncated, _ = envs[int(j)].step(action)
            returns[j] += float(reward)
            alive[j] = not (terminated or truncated)
    return returns


def learn_pendulum(
    seed: int,
    total_steps: int = 15_000,
    action_limit: float = 2.0,
    length: float = 1.0,
    eval_every: int = 1000,
    eval_episodes: int = 10,
    stop_at: float | None = None,
    precision: str = "fp32",
    threads: int | None = None,
    device: str = "cpu",
    update: str = "default",
) -> dict[str, Any]:
    """Train SAC on Pendulum of a fixed ``length`` and evaluate it every ``eval_every`` env steps.

    A FIFO replay of :data:`REPLAY_CAPACITY`, :data:`WARMUP_STEPS` uniform-random steps over the env's
    full action space, then policy actions; one update per env step once the buffer holds a batch
    (SPEC §2 r, also during the warm-up). SAC has the paper's configuration (SPEC §3.10: [256, 256],
    lr 3e-4, batch 512) with ``action_limit`` (SPEC §2 f: 2.0 is the full torque range). Every
    ``eval_every`` steps the deterministic policy runs ``eval_episodes`` episodes on its own evaluation
    envs (each seeded once from the ``eval_envs`` stream, then continuing its stream); the loop stops
    early once their mean return is >= ``stop_at``.

    ``threads``: torch threads (a process-wide setting; ``None`` leaves it). ``device``: where SAC computes.
    ``update``: the form of the SAC update (``SACConfig.update``: ``default`` or ``fast``).

    Returns:
        ``{"seed", "evals": [[step, mean_return], ...], "best" (None before the first evaluation),
        "reached_at" (step or None), "steps", "wall_s", "action_limit", "precision", "device",
        "torch_threads"}`` (plain data, JSON-ready).

    Raises:
        ValueError: a count below 1, a non-finite ``stop_at``, or a value SAC or the env rejects.
    """
    total_steps = check_int("total_steps", total_steps, 1)
    eval_every = check_int("eval_every", eval_every, 1)
    eval_episodes = check_int("eval_episodes", eval_episodes, 1)
    if stop_at is not None:
        check_real("stop_at", stop_at, hint="or None to train every step")
    t0 = time.perf_counter()
    streams = seed_streams(int(seed))
    env = make_env("pendulum", length, seed=stream_seed(streams["train_env"]))
    eval_seeds = np.random.default_rng(streams["eval_envs"]).integers(0, 2**31, eval_episodes)
    eval_envs = [make_env("pendulum", length, seed=int(s)) for s in eval_seeds]
    obs_space, act_space = env.observation_space, env.action_space
    assert isinstance(act_space, gym.spaces.Box) and obs_space.shape is not None  # Pendulum's spaces are Boxes
    obs_dim, act_dim = int(np.prod(obs_space.shape)), int(np.prod(act_space.shape))
    action_rng = np.random.default_rng(streams["actions"])
    buffer = make_buffer("fifo", REPLAY_CAPACITY, obs_dim, act_dim, seed=stream_seed(streams["buffer"]))
    sac = SAC(obs_dim, act_dim, SACConfig(action_limit=action_limit, precision=precision, num_threads=threads,
                                          device=device, update=update), seed=streams["torch"])
    settings = LoopSettings(warmup_steps=WARMUP_STEPS, batch_size=sac.config.batch_size,
                            episode_steps=env.max_episode_steps)
    loop = TrainLoop(env, sac, buffer, action_rng, settings, RunLogs())

    evals: list[list[float]] = []
    reached: int | None = None
    step = 0
    for step in range(1, total_steps + 1):
        loop.step()
        if step % eval_every == 0:
            mean_return = float(evaluate(sac, eval_envs).mean())
            evals.append([step, mean_return])
            if stop_at is not None and mean_return >= stop_at:
                reached = step
                break
    best = max((r for _, r in evals), default=None)
    return {"seed": int(seed), "evals": evals, "best": best, "reached_at": reached, "steps": step,
            "wall_s": time.perf_counter() - t0, "action_limit": action_limit, "precision": precision,
            "update": update, "device": str(device), "torch_threads": torch.get_num_threads()}
