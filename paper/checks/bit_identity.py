"""Check that a speed change to the learners left their numerics untouched, bit for bit.

Loads ``nn.py`` (where present), ``sac.py`` and ``curiosity.py`` from another checkout (e.g. ``git worktree add
/tmp/old HEAD~1``, or ``git archive HEAD~1 lib | tar -x -C /tmp/old``) beside this checkout's, feeds both the
same random batches and compares every tensor of the final states
(weights, targets, log α, Adam moments and step counts, RNG) and every loss. Covers the observation and
action sizes of Pendulum (3, 1), Hopper (11, 3) and Walker2d (17, 6), a state_dict round trip half-way,
and the curiosity ensemble (3 members, all three heads). Identical bits on one machine mean the shipped
results stay reproducible by the new code there (MKL's kernels differ between CPUs, so bits do too).

Usage: .venv/bin/python paper/checks/bit_identity.py OTHER_CHECKOUT [UPDATES]
Exit status 0 when everything is identical, 1 otherwise.
"""

from __future__ import annotations

import importlib.util
import sys
from collections.abc import Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import torch

from curiosity_replay.algos.buffers.storage import Batch

HERE = Path(__file__).resolve().parents[2]
DIMS = ((3, 1), (11, 3), (17, 6))
BATCH = 512


def load(path: Path, name: str) -> ModuleType:
    """Import one module file under its own name (so two versions can live side by side)."""
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise SystemExit(f"cannot import {path}")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def tensors(state: Any, prefix: str = "") -> Iterator[tuple[str, torch.Tensor]]:
    """Every tensor of a nested state_dict, by a dotted path."""
    if isinstance(state, torch.Tensor):
        yield prefix, state
    elif isinstance(state, dict):
        for k, v in state.items():
            yield from tensors(v, f"{prefix}.{k}")
    elif isinstance(state, (list, tuple)):
        for i, v in enumerate(state):
            yield from tensors(v, f"{prefix}[{i}]")


def random_batch(rng: np.random.Generator, obs_dim: int, act_dim: int) -> Batch:
    return Batch(rng.standard_normal((BATCH, obs_dim)).astype(np.float32),
                 rng.uniform(-1, 1, (BATCH, act_dim)).astype(np.float32),
                 rng.standard_normal(BATCH).astype(np.float32),
                 rng.standard_normal((BATCH, obs_dim)).astype(np.float32), rng.random(BATCH) < 0.05)


def compare_sac(old: ModuleType, new: ModuleType, obs_dim: int, act_dim: int, updates: int) -> list[str]:
    """Names of the tensors (and losses) that differ after ``updates`` updates on the same batches."""
    agents = [m.SAC(obs_dim, act_dim, m.SACConfig(), seed=1) for m in (old, new)]
    rng = np.random.default_rng(0)
    diffs: list[str] = []
    for i in range(updates):
        batch = random_batch(rng, obs_dim, act_dim)
        losses = [agent.update(batch) for agent in agents]
        diffs += [f"update {i}: {k}" for k in losses[0] if not torch.equal(losses[0][k], losses[1][k])]
        if i == updates // 2:
            agents[1].load_state_dict(agents[1].state_dict())
    obs = np.ones(obs_dim, np.float32)
    if not np.array_equal(agents[0].act(obs, deterministic=True), agents[1].act(obs, deterministic=True)):
        diffs.append("act")
    states = [dict(tensors(agent.state_dict())) for agent in agents]
    return diffs + [k for k in states[0] if not torch.equal(states[0][k], states[1][k])]


def compare_curiosity(old: ModuleType, new: ModuleType, updates: int) -> list[str]:
    """The same for the curiosity ensemble: scores of every new transition and the final weights."""
    obs_dim, act_dim = 11, 3
    ensembles = [m.CuriosityEnsemble(obs_dim, act_dim, members=3, weights=(1.0, 1.0, 1.0), fifo_capacity=2000,
                                     batch_size=BATCH, seed=3) for m in (old, new)]
    rng = np.random.default_rng(0)
    diffs: list[str] = []
    for i in range(BATCH + updates):
        o, a = rng.standard_normal(obs_dim), rng.uniform(-1, 1, act_dim)
        r, n = float(rng.standard_normal()), rng.standard_normal(obs_dim)
        scores = [e.score(o, a, r, n) for e in ensembles]
        if not np.array_equal(scores[0], scores[1]):
            diffs.append(f"score {i}")
        for e in ensembles:
            e.push(o, a, r, n)
            if i >= BATCH:
                e.update()
    params = [[p.detach() for net in e.nets.values() for p in net.parameters()] for e in ensembles]
    return diffs + [f"parameter {j}" for j, (p, q) in enumerate(zip(*params)) if not torch.equal(p, q)]


def main(argv: list[str]) -> int:
    if not argv or not (Path(argv[0]) / "lib/curiosity_replay/algos/sac.py").is_file():
        print(__doc__)
        return 2
    other, updates = Path(argv[0]).resolve(), int(argv[1]) if len(argv) > 1 else 300
    torch.set_num_threads(1)
    modules = {}
    shared = ("curiosity_replay.algos.nn", "curiosity_replay.algos.sac")
    saved = {name: sys.modules.get(name) for name in shared}
    for tag, root in (("other", other), ("this", HERE)):
        # sac.py and curiosity.py import the networks and the optimiser from curiosity_replay.algos.nn (older
        # checkouts: curiosity.py from curiosity_replay.algos.sac): point those names at this version's files.
        nn_file = root / "lib/curiosity_replay/algos/nn.py"
        if nn_file.is_file():
            sys.modules[shared[0]] = load(nn_file, f"nn_{tag}")
        sac = load(root / "lib/curiosity_replay/algos/sac.py", f"sac_{tag}")
        sys.modules[shared[1]] = sac
        modules[tag] = (sac, load(root / "lib/curiosity_replay/algos/curiosity.py", f"curiosity_{tag}"))
        for name, module in saved.items():  # the next checkout must not see this one's modules
            if module is None:
                sys.modules.pop(name, None)
            else:
                sys.modules[name] = module
    failed = False
    for obs_dim, act_dim in DIMS:
        diffs = compare_sac(modules["other"][0], modules["this"][0], obs_dim, act_dim, updates)
        verdict = "identical" if not diffs else "DIFFERS: " + ", ".join(diffs[:5])
        print(f"SAC obs {obs_dim:2d}, act {act_dim}: {verdict}")
        failed |= bool(diffs)
    diffs = compare_curiosity(modules["other"][1], modules["this"][1], updates)
    print(f"curiosity ensemble: {'identical' if not diffs else 'DIFFERS: ' + ', '.join(diffs[:5])}")
    return int(failed or bool(diffs))


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
