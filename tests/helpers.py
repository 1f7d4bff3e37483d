"""Shared helpers for the buffer tests: streams whose observation is the stream index."""

from __future__ import annotations

import numpy as np

from curiosity_replay.algos.buffers import ReplayBuffer


def push_stream(buf: ReplayBuffer, start: int, stop: int, *, task_of=None, curiosity=None, chunk: int = 0) -> None:
    """Push transitions ``start..stop-1`` whose obs[0] (and step) is the stream index.

    Args:
        task_of: function index array -> task ids (default 0).
        curiosity: function index array -> curiosity values (default None).
        chunk: add in batches of this size (0 = one transition per call).
    """
    obs_dim, act_dim = buf.obs_dim, buf.act_dim

    def fields(idx: np.ndarray) -> dict:
        obs = np.zeros((len(idx), obs_dim), np.float32)
        obs[:, 0] = idx
        return dict(
            obs=obs, action=np.zeros((len(idx), act_dim), np.float32), reward=idx.astype(np.float32) * 0.5,
            next_obs=obs + 1, terminated=(idx % 7 == 0),
            task=np.zeros(len(idx), np.int64) if task_of is None else task_of(idx), step=idx,
            curiosity=None if curiosity is None else curiosity(idx),
        )

    if chunk:
        for a in range(start, stop, chunk):
            f = fields(np.arange(a, min(a + chunk, stop)))
            buf.add(f.pop("obs"), f.pop("action"), f.pop("reward"), f.pop("next_obs"), f.pop("terminated"), **f)
        return
    idx_all = np.arange(start, stop)
    f = fields(idx_all)
    for i in range(len(idx_all)):
        buf.add(f["obs"][i], f["action"][i], f["reward"][i], f["next_obs"][i], f["terminated"][i],
                task=int(f["task"][i]), step=int(f["step"][i]),
                curiosity=None if f["curiosity"] is None else float(f["curiosity"][i]))


def stored_indices(buf: ReplayBuffer, part: str | None = None) -> np.ndarray:
    """Sorted stream indices held by the buffer (or by one of its parts)."""
    parts = buf.part_slots()
    slots = parts[part] if part else np.concatenate(list(parts.values()))
    return np.sort(buf.storage.obs[slots, 0].astype(np.int64))


def pendulum_task(idx: np.ndarray) -> np.ndarray:
    """Task ids of the Pendulum prolonged schedule (paper Table 2): change points 20 000 and 120 000."""
    return np.searchsorted([20_000, 120_000], idx, side="right")


def random_curiosity(idx: np.ndarray) -> np.ndarray:
    """A fixed pseudo-random, distinct value per index (keys never tie)."""
    return (np.sin(idx * 12.9898) * 43758.5453) % 1.0 + idx * 1e-12
