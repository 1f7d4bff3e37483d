"""``python -m benchmarks sb3_add``: the SB3 adapter's ``add`` beside Stable-Baselines3's own ``ReplayBuffer.add``.

One env step as SB3 stores it (``add(obs, next_obs, action, reward, done, infos)`` with one env), on the same
observations, in the same process, in interleaved rounds (each round times every setting once, so a change
of the machine's load falls on all of them alike). The settings:

* ``fifo``: the adapter with the ``fifo`` buffer, no curiosity: what the adapter itself costs;
* ``paper``: HRBTS with the paper's Appendix B parameters of ``--paper`` (Pendulum: 3 curiosity members,
  [256, 256], batch 512): one score and one Adam step of every net per add, the default;
* ``every<k>``: the same with ``curiosity_train_every=k, curiosity_updates=1`` (one training per k adds);
* ``every<k>_burst``: ``curiosity_train_every=k`` with k Adam steps at once (as many steps as ``paper``).

Every adapter is first filled with ``--warm`` adds (untimed) past ``curiosity_start``, so the timed adds
train. Each setting reports the median microseconds per add over the rounds, its ratio to SB3's (how many
times SB3's add it costs) and the ensemble updates it took while timed, counted by its
:class:`~curiosity_replay.algos.curiosity.TrainCadence`. ``--json`` prints one JSON object; ``--record FILE``
appends it to a CSV file (``benchmarks/record.py``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np

from benchmarks import record
from curiosity_replay.algos.buffers import CURIOSITY_BUFFERS
from curiosity_replay.integrations.sb3 import CuriosityReplayBuffer

#: Observation and action sizes of the paper's envs.
DIMS = {"pendulum": (3, 1), "hopper": (11, 3), "walker2d": (17, 6), "metaworld": (39, 4)}


def settings(every: int) -> dict[str, dict[str, Any]]:
    """Setting name -> the adapter's ``replay_buffer_kwargs`` (``paper`` is added by :func:`bench`)."""
    return {
        "fifo": {"kind": "fifo"},
        "paper": {"kind": "hrbts"},
        f"every{every}": {"kind": "hrbts", "curiosity_train_every": every, "curiosity_updates": 1},
        f"every{every}_burst": {"kind": "hrbts", "curiosity_train_every": every},
    }


def _stream(obs_dim: int, act_dim: int, length: int, seed: int = 1) -> dict[str, np.ndarray]:
    """Env-like float32 transitions of one env, shaped as SB3 hands them to ``add`` (a leading env axis)."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((length, 1, obs_dim)).astype(np.float32)
    return {"obs": obs, "next_obs": obs + np.float32(0.01),
            "action": rng.uniform(-1, 1, (length, 1, act_dim)).astype(np.float32),
            "reward": rng.standard_normal((length, 1)).astype(np.float32), "done": np.zeros((length, 1), bool)}


def _adder(buf: Any, data: dict[str, np.ndarray]) -> Any:
    infos = [{"task_id": 0, "TimeLimit.truncated": False}]

    def add(j: int) -> None:
        buf.add(data["obs"][j], data["next_obs"][j], data["action"][j], data["reward"][j], data["done"][j], infos)

    return add


def bench(paper: tuple[str, str], buffer_size: int, adds: int, rounds: int, warm: int, every: int,
          curiosity_start: int | None = None, names: list[str] | None = None) -> dict[str, Any]:
    """Time SB3's ``add`` and the adapter's at each setting (:func:`settings`); the result as a dict."""
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_dim, act_dim = DIMS[paper[0]]
    obs_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float32)
    act_space = spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
    data = _stream(obs_dim, act_dim, warm + adds * rounds)
    chosen = {n: kw for n, kw in settings(every).items() if names is None or n in names}
    start: dict[str, Any] = {} if curiosity_start is None else {"curiosity_start": curiosity_start}
    bufs: dict[str, Any] = {"sb3": ReplayBuffer(buffer_size, obs_space, act_space, device="cpu", n_envs=1)}
    for name, kwargs in chosen.items():
        trains = kwargs["kind"] in CURIOSITY_BUFFERS  # the adapter refuses curiosity settings for the other kinds
        bufs[name] = CuriosityReplayBuffer(buffer_size, obs_space, act_space, device="cpu", seed=0, paper=paper,
                                           **(start if trains else {}), **kwargs)
    adders = {name: _adder(buf, data) for name, buf in bufs.items()}
    for add in adders.values():
        for j in range(warm):
            add(j)
    updates_before = {n: b.cadence.n_updates for n, b in bufs.items() if n != "sb3"}
    per_round: dict[str, list[float]] = {name: [] for name in bufs}
    for r in range(rounds):
        lo = warm + r * adds
        for name, add in adders.items():
            t0 = time.perf_counter()
            for j in range(lo, lo + adds):
                add(j)
            per_round[name].append((time.perf_counter() - t0) / adds * 1e6)
    sb3_us = float(np.median(per_round["sb3"]))
    rows = []
    for name in chosen:
        us = float(np.median(per_round[name]))
        ratios = [a / b for a, b in zip(per_round[name], per_round["sb3"])]
        rows.append({"setting": name, "add_us": us, "ratio_vs_sb3": us / sb3_us,
                     "ratio_vs_sb3_per_round": ratios, "updates": bufs[name].cadence.n_updates - updates_before[name],
                     "adds": adds * rounds, "kwargs": chosen[name]})
    return {"paper": list(paper), "buffer_size": buffer_size, "obs_dim": obs_dim, "act_dim": act_dim,
            "sb3_add_us": sb3_us, "settings": rows}


def _summary(result: dict[str, Any]) -> str:
    """One line: each setting's ratio to SB3's add (the ``summary`` column of ``--record``)."""
    parts = ", ".join(f"{r['setting']} {r['ratio_vs_sb3']:.1f}x" for r in result["settings"])
    return f"adapter add / SB3 add ({result['sb3_add_us']:.1f} us): {parts}"


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks sb3_add``: the table or ``--json``; 0 on success, 2 on bad arguments."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks sb3_add", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--paper", default="pendulum,prolonged", help="env,setting of the Appendix B table")
    parser.add_argument("--buffer-size", type=int, default=20_000, help="N (default: Pendulum's)")
    parser.add_argument("--adds", type=int, default=160, help="timed adds per setting and round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--warm", type=int, default=600, help="untimed adds first (past curiosity_start)")
    parser.add_argument("--every", type=int, default=16, help="k of the cheaper settings")
    parser.add_argument("--curiosity-start", type=int, default=None, help="default: the curiosity batch size")
    parser.add_argument("--settings", default=None, help="comma-separated subset of the settings")
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--record", metavar="FILE", help="also append the result as a row of this CSV file")
    args = parser.parse_args(argv)
    paper = tuple(p.strip() for p in args.paper.split(","))
    if len(paper) != 2 or paper[0] not in DIMS:
        parser.error(f"--paper must be env,setting with env one of {', '.join(DIMS)}; got {args.paper!r}")
    known = settings(args.every)
    names = None if args.settings is None else [n.strip() for n in args.settings.split(",") if n.strip()]
    if names is not None and (not names or set(names) - set(known)):
        parser.error(f"--settings: choose from {', '.join(known)}; got {args.settings!r}")
    if min(args.adds, args.rounds, args.every, args.buffer_size) < 1 or args.warm < 0:
        parser.error("--adds, --rounds, --every and --buffer-size must be >= 1 and --warm >= 0")

    import torch

    torch.set_num_threads(args.threads)
    result = bench((paper[0], paper[1]), args.buffer_size, args.adds, args.rounds, args.warm, args.every,
                   args.curiosity_start, names)
    result["config"] = vars(args)
    if args.record:
        record.append(args.record, "sb3_add", list(sys.argv[1:] if argv is None else argv), _summary(result), result)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"{paper[0]}/{paper[1]}, N = {args.buffer_size}; median of {args.rounds} rounds of {args.adds} adds after "
          f"{args.warm} untimed; torch threads {args.threads}")
    print(f"{'setting':16s} {'us/add':>9s} {'x SB3':>7s} {'updates/add':>12s}")
    print(f"{'SB3 ReplayBuffer':16s} {result['sb3_add_us']:>9.1f} {1:>6.1f}x {'':>12s}")
    for r in result["settings"]:
        print(f"{r['setting']:16s} {r['add_us']:>9.1f} {r['ratio_vs_sb3']:>6.1f}x {r['updates'] / r['adds']:>12.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
