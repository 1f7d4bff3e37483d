"""``python -m benchmarks buffers``: insert and sample rates beside Stable-Baselines3.

Every buffer is filled past its capacity first (so inserts pay for evictions, heap replacements and
boundaries), then timed in its steady state on the per-env-step hot path: one ``add`` of a single
transition and one ``sample(512)`` converted to torch tensors, as the SAC update consumes it.
Stable-Baselines3's ``ReplayBuffer`` (whose ``sample`` returns torch tensors) is measured in the same
run on the same shapes. The budget, :data:`BUDGET_MS` of buffer work per env step, is 3 % of a SAC
update at the paper's configuration on the reference machine (the update time it assumes is recorded
in ``benchmarks/README.md``, with the recorded results). ``--json`` prints one JSON object instead of
the table; ``--record FILE`` appends the result to a CSV file.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from benchmarks import record
from curiosity_replay.algos.buffers import BUFFER_NAMES, make_buffer

#: Buffer milliseconds allowed per env step: 3 % of a 15 ms SAC update (benchmarks/README.md).
BUDGET_MS = 0.45


def _median_time_per_call(fn: Callable[[int], object], calls: int, repeats: int) -> float:
    """Median over ``repeats`` of the mean seconds per call of ``fn(i)`` for ``calls`` calls."""
    times = []
    for r in range(repeats):
        start = time.perf_counter()
        for i in range(calls):
            fn(r * calls + i)
        times.append((time.perf_counter() - start) / calls)
    return float(np.median(times))


def _stream(obs_dim: int, act_dim: int, length: int, seed: int) -> dict[str, np.ndarray]:
    """Env-like transitions: float64 observations (as MuJoCo returns them), float32 actions."""
    rng = np.random.default_rng(seed)
    obs = rng.standard_normal((length, obs_dim))
    return {
        "obs": obs,
        "next_obs": obs + 0.01,
        "action": rng.uniform(-1, 1, (length, act_dim)).astype(np.float32),
        "reward": rng.standard_normal(length),
        "terminated": rng.random(length) < 0.001,
        "curiosity": rng.gamma(2.0, 0.1, length),
    }


def bench_ours(name: str, capacity: int, obs_dim: int, act_dim: int, adds: int, samples: int,
               batch_size: int, repeats: int) -> dict[str, Any]:
    """Time our buffer ``name``: a batch fill to 1.5x ``capacity`` over three tasks, then the median
    microseconds of one single ``add`` and of one ``sample(batch_size)`` handed to torch, over ``repeats``
    rounds of ``adds`` and ``samples`` calls. Returns buffer, len, fill_s, add_us and sample_us."""
    import torch

    params: dict[str, Any] = {"n": 2000, "k": 30_000, "m": 0.2} if name in ("hrbts", "hcb_ts") else {}
    buf = make_buffer(name, capacity, obs_dim, act_dim, seed=0, **params)
    fill = int(capacity * 1.5)
    data = _stream(obs_dim, act_dim, fill + adds * repeats, seed=1)
    # Three tasks over the fill, so the oracle splits into sub-reservoirs as in the paper's streams.
    task = np.minimum(np.arange(len(data["obs"])) * 3 // fill, 2)
    start = time.perf_counter()
    buf.add(data["obs"][:fill], data["action"][:fill], data["reward"][:fill], data["next_obs"][:fill],
            data["terminated"][:fill], task=task[:fill], step=np.arange(fill), curiosity=data["curiosity"][:fill])
    fill_s = time.perf_counter() - start

    def add(i: int) -> None:
        j = fill + i
        buf.add(data["obs"][j], data["action"][j], float(data["reward"][j]), data["next_obs"][j],
                bool(data["terminated"][j]), task=int(task[j]), step=j, curiosity=float(data["curiosity"][j]))

    def sample(_: int) -> None:
        b = buf.sample(batch_size)
        for field in (b.obs, b.action, b.reward, b.next_obs, b.terminated):
            torch.from_numpy(field)

    add_s = _median_time_per_call(add, adds, repeats)
    sample_s = _median_time_per_call(sample, samples, repeats)
    return {"buffer": name, "len": len(buf), "fill_s": fill_s, "add_us": add_s * 1e6, "sample_us": sample_s * 1e6}


def bench_sb3(capacity: int, obs_dim: int, act_dim: int, adds: int, samples: int, batch_size: int,
              repeats: int) -> dict[str, Any]:
    """The same measurement as :func:`bench_ours` on Stable-Baselines3's ``ReplayBuffer`` (filled one add at a
    time: it has no batch add), on the same stream, in the same process."""
    from gymnasium import spaces
    from stable_baselines3.common.buffers import ReplayBuffer

    obs_space = spaces.Box(-np.inf, np.inf, (obs_dim,), np.float64)
    act_space = spaces.Box(-1.0, 1.0, (act_dim,), np.float32)
    buf = ReplayBuffer(capacity, obs_space, act_space, device="cpu", n_envs=1)
    fill = int(capacity * 1.5)
    data = _stream(obs_dim, act_dim, fill + adds * repeats, seed=1)
    infos: list[dict[str, Any]] = [{}]

    def add(j: int) -> None:
        buf.add(data["obs"][j][None], data["next_obs"][j][None], data["action"][j][None],
                np.array([data["reward"][j]]), np.array([data["terminated"][j]]), infos)

    start = time.perf_counter()
    for j in range(fill):
        add(j)
    fill_s = time.perf_counter() - start
    add_s = _median_time_per_call(lambda i: add(fill + i), adds, repeats)
    sample_s = _median_time_per_call(lambda _: buf.sample(batch_size), samples, repeats)
    return {"buffer": "sb3 ReplayBuffer", "len": buf.size(), "fill_s": fill_s, "add_us": add_s * 1e6,
            "sample_us": sample_s * 1e6}


def _table(rows: list[dict[str, Any]], sb3_step_us: float) -> str:
    header = (f"{'buffer':18s} {'len':>7s} {'add us':>8s} {'adds/s':>9s} {'sample us':>10s} {'samples/s':>10s} "
              f"{'step us':>8s} {'vs SB3':>7s} {'of budget':>9s}")
    lines = [header, "-" * len(header)]
    for r in rows:
        step_us = r["add_us"] + r["sample_us"]
        lines.append(
            f"{r['buffer']:18s} {r['len']:>7d} {r['add_us']:>8.1f} {1e6 / r['add_us']:>9.0f} {r['sample_us']:>10.1f} "
            f"{1e6 / r['sample_us']:>10.0f} {step_us:>8.1f} {sb3_step_us / step_us:>6.2f}x "
            f"{step_us / (BUDGET_MS * 1e3):>8.1%}"
        )
    return "\n".join(lines)


def _summary(rows: list[dict[str, Any]], sb3: dict[str, Any]) -> str:
    """Each buffer's add + sample microseconds per step, and SB3's (the ``summary`` column of ``--record``)."""
    ours = ", ".join(f"{r['buffer']} {r['step_us']:.1f}" for r in rows)
    return f"us/step (add + sample): {ours}; SB3 {sb3['add_us'] + sb3['sample_us']:.1f}"


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks buffers``: every buffer beside SB3's, as a table or ``--json``; 0 on success."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks buffers", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--capacity", type=int, default=100_000)
    parser.add_argument("--obs-dim", type=int, default=17, help="default: Walker2d-v5")
    parser.add_argument("--act-dim", type=int, default=6, help="default: Walker2d-v5")
    parser.add_argument("--batch-size", type=int, default=512)
    parser.add_argument("--adds", type=int, default=5000, help="timed single adds per repeat")
    parser.add_argument("--samples", type=int, default=500, help="timed samples per repeat")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--buffers", default=",".join(BUFFER_NAMES), help="comma-separated buffer names")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (the gathers are single-threaded)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    parser.add_argument("--record", metavar="FILE", help="also append the result as a row of this CSV file "
                                                         "(benchmarks/record.py; e.g. benchmarks/results.csv)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.buffers.split(",") if n.strip()]
    unknown = sorted(set(names) - set(BUFFER_NAMES))
    if unknown:
        parser.error(f"unknown buffer(s) {unknown}; allowed: {', '.join(BUFFER_NAMES)}")
    if args.capacity < 1 or args.batch_size > args.capacity:
        parser.error("--capacity must be >= 1 and >= --batch-size")

    import torch

    torch.set_num_threads(args.threads)
    common = (args.capacity, args.obs_dim, args.act_dim, args.adds, args.samples, args.batch_size, args.repeats)
    sb3 = bench_sb3(*common)
    rows = [bench_ours(name, *common) for name in names]
    sb3_step = sb3["add_us"] + sb3["sample_us"]
    for r in rows:
        r["step_us"] = r["add_us"] + r["sample_us"]
        r["speedup_vs_sb3"] = sb3_step / r["step_us"]
        r["budget_share"] = r["step_us"] / (BUDGET_MS * 1e3)
    result = {"config": vars(args), "sb3": sb3, "buffers": rows, "budget_ms": BUDGET_MS}
    if args.record:
        record.append(args.record, "buffers", list(sys.argv[1:] if argv is None else argv), _summary(rows, sb3),
                      result)
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(f"capacity {args.capacity}, obs {args.obs_dim}, act {args.act_dim}, batch {args.batch_size}; "
          f"median of {args.repeats} x ({args.adds} adds, {args.samples} samples); "
          f"step = one add + one sample converted to torch; budget {BUDGET_MS} ms/step")
    print(_table([sb3, *rows], sb3_step))
    worst = max(rows, key=lambda r: r["step_us"])
    fifo = next((r for r in rows if r["buffer"] == "fifo"), None)
    print(f"\nslowest: {worst['buffer']} at {worst['step_us']:.0f} us/step = {worst['budget_share']:.1%} of the budget"
          + (f"; fifo vs SB3: {fifo['speedup_vs_sb3']:.2f}x" if fifo else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
