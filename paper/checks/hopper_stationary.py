"""Learning check of issue 3: stationary Hopper-v5 (default gear), SAC at the paper's configuration.

SAC [256, 256], batch 512, lr 3e-4, one update per env step, a FIFO of 50 000, 1024 uniform warm-up
steps; the mean deterministic return of 10 evaluation episodes every 5 000 steps is printed as JSON.
Not a test (it takes ~25 minutes on one core).

Usage: .venv/bin/python paper/checks/hopper_stationary.py [SEED] [STEPS] [UPDATE]

UPDATE is ``SACConfig.update`` (``default`` or ``fast``; ``paper/checks/fast_update_learning.py`` runs both).
"""

from __future__ import annotations

import json
import sys
import time

import gymnasium as gym
import numpy as np
import torch

from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.algos.sac import SAC, SACConfig

WARMUP, EVAL_EVERY, EVAL_EPISODES, BATCH = 1024, 5000, 10, 512


def evaluate(agent: SAC, env: gym.Env, index: int) -> float:
    returns = []
    for episode in range(EVAL_EPISODES):
        obs, _ = env.reset(seed=10_000 + 100 * index + episode)
        done, total = False, 0.0
        while not done:
            obs, reward, term, trunc, _ = env.step(agent.act(obs.astype(np.float32), deterministic=True))
            total += float(reward)
            done = term or trunc
        returns.append(total)
    return float(np.mean(returns))


def main(seed: int = 0, steps: int = 100_000, update: str = "default") -> None:
    torch.set_num_threads(1)
    env, eval_env = gym.make("Hopper-v5"), gym.make("Hopper-v5")
    agent = SAC(11, 3, SACConfig(update=update), seed=seed)
    buf = make_buffer("fifo", 50_000, 11, 3, seed=seed)
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    start = time.perf_counter()
    for t in range(steps):
        action = rng.uniform(-1, 1, 3).astype(np.float32) if t < WARMUP else agent.act(obs.astype(np.float32))
        next_obs, reward, term, trunc, _ = env.step(action)
        buf.add(obs, action, float(reward), next_obs, bool(term), task=0, step=t)
        if len(buf) >= BATCH:
            agent.update(buf.sample(BATCH))
        obs = env.reset()[0] if term or trunc else next_obs
        if (t + 1) % EVAL_EVERY == 0:
            ret = evaluate(agent, eval_env, (t + 1) // EVAL_EVERY)
            print(json.dumps({"step": t + 1, "eval_return": round(ret, 1),
                              "wall_s": round(time.perf_counter() - start)}), flush=True)


if __name__ == "__main__":
    main(*(int(a) for a in sys.argv[1:3]), *sys.argv[3:4])
