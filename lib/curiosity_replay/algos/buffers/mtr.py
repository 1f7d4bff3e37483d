"""Multi-timescale replay (MTR; Kaplanis et al. 2020, as the authors ran it; SPEC §3.4, §2 o).

A cascade of n_sub FIFO sub-buffers of N // n_sub slots each. A transition pushed out of sub-buffer i
is promoted into sub-buffer i+1 with probability beta; otherwise it is parked in the overflow FIFO
(``no_waste``, the authors' default) or discarded. With no_waste the total stays at
max_size = n_sub·(N // n_sub) once that many transitions arrived, by dropping the overflow's oldest.
Only slot indices move between parts; rows are written once, on arrival.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from curiosity_replay import statecheck as sc
from curiosity_replay.algos.buffers.base import ReplayBuffer, largest_remainder_split
from curiosity_replay.algos.buffers.fifo import SlotRing
from curiosity_replay.algos.buffers.storage import Row
from curiosity_replay.validation import check_bool, check_int, check_real

#: The Kaplanis et al. defaults, offered as ``mtr_variant="kaplanis"`` (SPEC §2 o).
KAPLANIS = {"n_sub": 20, "beta": 0.85}


class MultiTimescaleBuffer(ReplayBuffer):
    """MTR (``buffer="mtr"``); defaults 3 sub-buffers, beta 0.5, overflow on (SPEC §2 o).

    Sampling splits the batch over [overflow, S_0, ..., S_last] by largest remainder on their sizes,
    uniform with replacement inside each, so overall it is close to uniform over what is stored.
    """

    kind = "mtr"

    def __init__(self, capacity: int, obs_dim: int, act_dim: int, seed: int, n_sub: int = 3,
                 beta: float = 0.5, no_waste: bool = True) -> None:
        n_sub = check_int("n_sub", n_sub, 1)
        if check_int("capacity", capacity, 1) < n_sub:
            raise ValueError(f"capacity {capacity} is smaller than n_sub={n_sub}: each sub-buffer needs >= 1 slot")
        beta = check_real("beta (promotion probability)", beta, 0.0, 1.0)
        self.n_sub, self.beta, self.no_waste = n_sub, beta, check_bool("no_waste", no_waste)
        self.sub_capacity = capacity // n_sub
        self.max_size = n_sub * self.sub_capacity
        # One spare slot: the arriving row is written before the overflow drops its oldest.
        super().__init__(capacity, obs_dim, act_dim, seed, n_slots=self.max_size + 1)
        self.subs = [SlotRing(self.sub_capacity) for _ in range(n_sub)]
        self.overflow = SlotRing(self.max_size)

    def config(self) -> dict[str, Any]:
        return {**super().config(), "n_sub": self.n_sub, "beta": self.beta, "no_waste": self.no_waste}

    def __len__(self) -> int:
        return self.overflow.size + sum(s.size for s in self.subs)

    def _add_row(self, row: Row) -> None:
        moving = self.subs[0].push(self._new_slot(row))
        level = 1
        while moving >= 0 and level < self.n_sub:
            if self.rng.random() < self.beta:  # promoted to a slower sub-buffer
                moving = self.subs[level].push(moving)
                level += 1
            else:
                if self.no_waste:
                    self.overflow.push(moving)
                else:
                    self.storage.free_slot(moving)
                moving = -1
        if moving >= 0:  # fell out of the last sub-buffer
            self.storage.free_slot(moving)
        if self.no_waste and self.n_added > self.max_size and self.overflow.size:
            self.storage.free_slot(self.overflow.pop_oldest())

    def _parts(self) -> list[SlotRing]:
        return [self.overflow, *self.subs]

    def _sample_slots(self, batch_size: int) -> np.ndarray:
        parts = self._parts()
        draws = largest_remainder_split(batch_size, np.array([p.size for p in parts]))
        return np.concatenate([p.sample(int(d), self.rng) for p, d in zip(parts, draws) if d])

    def part_slots(self) -> dict[str, np.ndarray]:
        parts = {"overflow": self.overflow.ordered()}
        parts.update({f"sub{j}": s.ordered() for j, s in enumerate(self.subs)})
        return parts

    def _policy_state(self) -> dict[str, Any]:
        return {"parts": [p.state_dict() for p in self._parts()]}

    def _check_policy_state(self, state: dict[str, Any], n_added: int) -> np.ndarray:
        parts = sc.check_keys("policy", state, ("parts",))["parts"]
        if not isinstance(parts, list) or len(parts) != len(self._parts()):
            raise ValueError(f"state entry 'policy.parts' must list {len(self._parts())} rings (overflow, then "
                             f"{self.n_sub} sub-buffers)")
        n = self.storage.capacity
        return np.concatenate([ring.check_state(f"policy.parts[{i}]", saved, n)
                               for i, (ring, saved) in enumerate(zip(self._parts(), parts))])

    def _load_policy_state(self, state: dict[str, Any]) -> None:
        for part, saved in zip(self._parts(), state["parts"]):
            part.load_state_dict(saved)
