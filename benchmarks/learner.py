"""Learner benchmark: env steps per second of our SAC (alone and with the curiosity ensemble as HRBTS
runs it) beside Stable-Baselines3's SAC, all measured in the same process on ``Pendulum-v1``.

Every engine runs the paper's configuration (SPEC §3.10, §3.11, §4.7): [256, 256] networks, batch 512,
lr 3e-4, a uniform replay of 20 000 transitions, 1024 uniform-random warm-up steps, then one gradient
update per env step. Our engines are trained by the runs' own loop
(:class:`~curiosity_replay.experiments.loop.TrainLoop`), so what is timed is what trains a run: the
library's pendulum (``Pendulum-v1`` in the non-stationary wrapper, at length 1.0) and, as in a run, SAC
updates from the first full batch on, also during the warm-up (SB3 starts at ``learning_starts``). The timed
part is the ``--steps`` steps after the warm-up, where every engine acts with its policy and updates once
per step. To be fair under a
fluctuating machine load, the timed steps are split into ``--rounds`` slices and the engines take turns;
the load that *other* processes put on the machine during each engine's slices is reported beside its
rate. The update's arithmetic rate is set against a plain ``torch.matmul`` peak measured in the same run.

Usage: ``python -m benchmarks learner [--steps 3000] [--threads 1] [--json]``.

Recorded results (date, machine, command, numbers, commit) are in ``benchmarks/README.md``;
``--record FILE`` appends this run's result to a CSV file.

``--json`` also gives, for the same run: ``step_roofline`` and ``step_roofline_curiosity``,
the matrix-product FLOPs of one whole env step (act and update; with curiosity also the score and the
ensemble step) over (the peak of the 512x256x256 float32 products, ``mm`` or ``bmm``, measured in the
same run x the measured step time); ``step_ms_breakdown`` (and ``..._curiosity``), the milliseconds per
timed step spent in env, act, buffer, update and curiosity (the loop's
:class:`~curiosity_replay.experiments.loop.PartTimer`: ``env`` includes the schedule, reset and bookkeeping,
``curiosity`` the score with its logged details, the feed and the ensemble step); and ``targets``, the
project's speed goals (:data:`TARGETS`), which the table prints beside the measured values.
``--device cuda`` runs every engine on the GPU (our SAC, our curiosity ensemble and SB3); there the
breakdown charges queued device work to the part that next waits for the device (``act``).

Our engines store into the library's ``fifo`` buffer (:func:`~curiosity_replay.algos.buffers.make_buffer`),
so ``buffer`` in the breakdown is what a run pays for its replay. The learning check that trains SAC on
Pendulum to a return threshold, through the same loop, is
:func:`curiosity_replay.experiments.learning.learn_pendulum`.
"""

from __future__ import annotations

import argparse
import ctypes
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from benchmarks import record
from curiosity_replay.algos.buffers import ReplayBuffer, make_buffer
from curiosity_replay.algos.curiosity import CuriosityEnsemble
from curiosity_replay.algos.nn import resolve_device
from curiosity_replay.algos.sac import SAC, SACConfig, update_flops
from curiosity_replay.experiments.learning import REPLAY_CAPACITY, WARMUP_STEPS
from curiosity_replay.experiments.loop import PARTS, LoopSettings, PartTimer, TrainLoop
from curiosity_replay.experiments.runner import RunLogs, env_seed, seed_streams, stream_seed
from curiosity_replay.tasks.envs import make_env

ENV_ID = "Pendulum-v1"
CAPACITY = REPLAY_CAPACITY
BATCH = 512
WARMUP = WARMUP_STEPS
HIDDEN = (256, 256)
LR = 3e-4
#: The project's speed goals for one env step, printed beside the measured values: how close a step comes to
#: the measured matrix-product peak, and how much faster than SB3 it is. Never asserted in a timed test, since
#: a shared machine's speed changes from run to run.
TARGETS = {"step_roofline": 0.85, "step_roofline_curiosity": 0.85, "ratio": 2.2, "curiosity_ratio": 1.4}


# --------------------------------------------------------------------------------------------------
# Small pieces: allocator setting, CPU-load probe
# --------------------------------------------------------------------------------------------------


def keep_freed_memory() -> bool:
    """Ask glibc to keep freed blocks instead of returning them to the OS (a process-wide setting).

    An autograd update allocates and frees dozens of ~1 MB activation tensors; with glibc's defaults the
    freed top of the heap is often returned to the OS and faulted in again, page by page, on the next
    update (the measured fault count is in ``benchmarks/README.md``). Raising the mmap and trim thresholds keeps
    that memory. Our SAC reuses its own buffers and does not need this. Returns False where glibc is not
    available (nothing changed).
    """
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    return bool(libc.mallopt(m_mmap_threshold, 1 << 30)) and bool(libc.mallopt(m_trim_threshold, 1 << 30))


class OtherLoad:
    """Average number of cores that *other* processes kept busy between :meth:`start` and :meth:`stop`.

    Reads the machine's busy time from ``/proc/stat`` and subtracts this process's CPU time; NaN where
    ``/proc/stat`` does not exist.
    """

    def __init__(self) -> None:
        self.cpu_s = 0.0
        self.wall_s = 0.0
        self._t0: tuple[float, float, float] | None = None

    @staticmethod
    def _read() -> tuple[float, float, float]:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        busy = (sum(v[:8]) - v[3] - v[4]) / os.sysconf("SC_CLK_TCK")
        t = os.times()
        return busy, t.user + t.system, time.perf_counter()

    def start(self) -> None:
        try:
            self._t0 = self._read()
        except OSError:
            self._t0 = None

    def stop(self) -> None:
        if self._t0 is None:
            self.cpu_s = math.nan
            return
        b1, own1, w1 = self._read()
        b0, own0, w0 = self._t0
        self.cpu_s += max(0.0, (b1 - b0) - (own1 - own0))
        self.wall_s += w1 - w0

    @property
    def cores(self) -> float:
        return self.cpu_s / self.wall_s if self.wall_s > 0 else math.nan


def _dims(env: gym.Env) -> tuple[int, int]:
    """(obs_dim, act_dim) of a Box-observation, Box-action env."""
    obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
    assert obs_shape is not None and act_shape is not None
    return int(obs_shape[0]), int(act_shape[0])


# --------------------------------------------------------------------------------------------------
# Engines: each keeps its state across the timed slices
# --------------------------------------------------------------------------------------------------


class OursEngine:
    """Our SAC on Pendulum, trained by the runs' own loop (:class:`~curiosity_replay.experiments.loop.TrainLoop`),
    optionally with a CuriosityEnsemble that scores, feeds and trains every step as in a run.

    Built as a run builds its parts (SPEC §3.12's streams, seeded by their names): the pendulum of
    :func:`~curiosity_replay.tasks.envs.make_env` at length 1.0, the library's ``fifo`` buffer, and for the
    curiosity engine the ensemble as HRBTS runs it (SPEC §3.5, §3.11: score the new transition and log its
    details, push it into the curiosity FIFO, feed ``"new"``, one ensemble step per SAC update; a run that
    logs curiosity beside another buffer, ``curiosity.log_for_all``, pays the same).
    """

    def __init__(self, seed: int, precision: str, curiosity_members: int = 0, action_limit: float = 1.0,
                 device: str = "cpu", update: str = "default", warmup: int = WARMUP,
                 curiosity_thread: bool = False) -> None:
        streams = seed_streams(seed)
        env = make_env("pendulum", 1.0, seed=env_seed(streams["train_env"]))
        s, a = _dims(env)
        self.buffer: ReplayBuffer = make_buffer("fifo", CAPACITY, s, a, seed=stream_seed(streams["buffer"]))
        cfg = SACConfig(hidden=HIDDEN, lr=LR, batch_size=BATCH, action_limit=action_limit, precision=precision,
                        device=device, update=update)
        self.sac = SAC(s, a, cfg, seed=streams["torch"])
        self.ensemble = (
            CuriosityEnsemble(s, a, members=curiosity_members, weights=(0.0, 1.0, 0.0),
                              fifo_capacity=CAPACITY * 34 // 100, batch_size=BATCH, lr=LR, hidden=HIDDEN,
                              seed=stream_seed(streams["curiosity"]), device=device, fast=update == "fast")
            if curiosity_members else None
        )
        settings = LoopSettings(warmup_steps=warmup, batch_size=BATCH, episode_steps=env.max_episode_steps)
        self.loop = TrainLoop(env, self.sac, self.buffer, np.random.default_rng(streams["actions"]), settings,
                              RunLogs(), ensemble=self.ensemble, curiosity_thread=curiosity_thread)
        #: Times each part of the timed steps (:data:`PARTS`); the loop uses it after the warm-up.
        self.timer = PartTimer(PARTS)

    def warmup(self, n: int) -> None:
        """The first ``n`` steps, untimed: uniform-random actions (the loop's ``warmup_steps``), and as in a
        run one update per step as soon as the buffer holds a batch."""
        for _ in range(n):
            self.loop.step()
        self.loop.timer = self.timer

    def step_ms(self, steps: int) -> dict[str, float]:
        """Mean milliseconds per step of each part over the ``steps`` timed steps."""
        return {k: 1e3 * v / steps for k, v in self.timer.seconds.items()}

    def run(self, n: int) -> None:
        """``n`` timed steps (the policy acts; one SAC update, with curiosity also one ensemble step, each)."""
        for _ in range(n):
            self.loop.step()


class SB3Engine:
    """Stable-Baselines3's SAC with the same networks and schedule, advanced slice by slice."""

    def __init__(self, seed: int, warmup: int = WARMUP, device: str = "cpu") -> None:
        from stable_baselines3 import SAC as SB3SAC

        self.model = SB3SAC(
            "MlpPolicy", gym.make(ENV_ID), learning_rate=LR, buffer_size=CAPACITY, learning_starts=warmup,
            batch_size=BATCH, train_freq=1, gradient_steps=1, policy_kwargs={"net_arch": list(HIDDEN)},
            device=device, seed=seed, verbose=0,
        )

    def warmup(self, n: int) -> None:
        self.model.learn(total_timesteps=n, reset_num_timesteps=False)

    def run(self, n: int) -> None:
        self.model.learn(total_timesteps=n, reset_num_timesteps=False)


@dataclass
class Timing:
    """Accumulated wall time, steps and other-process load of one engine."""

    name: str
    seconds: float = 0.0
    steps: int = 0
    load: OtherLoad = field(default_factory=OtherLoad)
    #: CPU seconds of this process (all its threads) during the engine's slices.
    cpu_seconds: float = 0.0

    @property
    def steps_per_s(self) -> float:
        return self.steps / self.seconds if self.seconds > 0 else math.nan

    @property
    def cpu_steps_per_s(self) -> float:
        """Steps per CPU second: on a machine that other processes share, the rate that the time slices
        given to them do not distort (a wall-clock rate counts the time the process waited for the core)."""
        return self.steps / self.cpu_seconds if self.cpu_seconds > 0 else math.nan


def _timed(timing: Timing, fn: Callable[[int], None], n: int) -> None:
    timing.load.start()
    c0, t0 = time.process_time(), time.perf_counter()
    fn(n)
    timing.seconds += time.perf_counter() - t0
    timing.cpu_seconds += time.process_time() - c0
    timing.load.stop()
    timing.steps += n


# --------------------------------------------------------------------------------------------------
# Arithmetic rate
# --------------------------------------------------------------------------------------------------


def matmul_peak_gflops(m: int = 512, k: int = 256, n: int = 256, reps: int = 200, trials: int = 5,
                       members: int = 0, device: str = "cpu") -> float:
    """Best-of-``trials`` float32 rate of ``(m, k) @ (k, n)`` products at the current thread count:
    ``torch.matmul`` if ``members`` is 0, else ``torch.bmm`` over ``members`` stacked products (the
    critics' and the curiosity members' layout). On a GPU each trial ends with a synchronisation."""
    dev = torch.device(device)
    gen = torch.Generator().manual_seed(0)
    lead = (members,) if members else ()
    a = torch.randn(*lead, m, k, generator=gen).to(dev)
    b = torch.randn(*lead, k, n, generator=gen).to(dev)
    out = torch.empty(*lead, m, n, device=dev)
    product = torch.bmm if members else torch.matmul
    sync = torch.cuda.synchronize if dev.type == "cuda" else (lambda: None)
    best = 0.0
    for _ in range(trials):
        for _ in range(10):
            product(a, b, out=out)
        sync()
        t0 = time.perf_counter()
        for _ in range(reps):
            product(a, b, out=out)
        sync()
        best = max(best, 2.0 * max(members, 1) * m * k * n * reps / (time.perf_counter() - t0) / 1e9)
    return best


def product_peak_gflops(device: str = "cpu", members: int = 3) -> float:
    """The peak of the step's dominant product shape, 512x256x256 in float32: the best of ``mm``, ``bmm``
    of the twin critics (2) and ``bmm`` of ``members`` curiosity members: the
    shapes that dominate a step, so the roofline compares the step with the fastest of its own products."""
    return max(matmul_peak_gflops(device=device), matmul_peak_gflops(members=2, device=device),
               matmul_peak_gflops(members=max(members, 1), device=device))


def act_flops(obs_dim: int, act_dim: int, hidden: Sequence[int]) -> int:
    """Matrix-product FLOPs of one ``SAC.act`` on one observation (the policy forward)."""
    return sum(2 * i * o for i, o in itertools.pairwise([obs_dim, *hidden, 2 * act_dim]))


def score_flops(obs_dim: int, act_dim: int, hidden: Sequence[int], members: int) -> int:
    """Matrix-product FLOPs of scoring one transition with ``members`` inverse models (forward only)."""
    return members * sum(2 * i * o for i, o in itertools.pairwise([2 * obs_dim, *hidden, act_dim]))


def ensemble_update_flops(obs_dim: int, act_dim: int, hidden: Sequence[int], batch: int, members: int) -> int:
    """Matrix-product FLOPs of one inverse-model ensemble step: forward, weight gradients of every layer,
    input gradients above the first layer, for each member (SPEC §3.5)."""
    widths = [2 * obs_dim, *hidden, act_dim]
    layers = [2 * batch * i * o for i, o in itertools.pairwise(widths)]
    return members * (2 * sum(layers) + sum(layers[1:]))


def update_only_rate(engine: OursEngine, n: int, trials: int = 3) -> float:
    """Best-of-``trials`` SAC updates per second on batches drawn from the engine's filled buffer."""
    batches = [engine.buffer.sample(BATCH) for _ in range(8)]
    sync = torch.cuda.synchronize if engine.sac.device.type == "cuda" else (lambda: None)
    best = 0.0
    for _ in range(trials):
        sync()
        t0 = time.perf_counter()
        for i in range(n):
            engine.sac.update(batches[i % len(batches)])
        sync()
        best = max(best, n / (time.perf_counter() - t0))
    return best


# --------------------------------------------------------------------------------------------------
# CLI
# --------------------------------------------------------------------------------------------------


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m benchmarks learner", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=3000, help="timed env steps per engine after the warm-up")
    p.add_argument("--warmup", type=int, default=WARMUP, help="uniform-random steps before the timed part")
    p.add_argument("--threads", type=int, default=1,
                   help="torch threads for every engine (default 1: on 2 cores, 2 threads are faster only "
                        "on an otherwise idle machine and collapse when another process shares a core)")
    p.add_argument("--precision", choices=("fp32", "bf16"), default="fp32", help="our SAC's precision")
    p.add_argument("--rounds", type=int, default=3, help="slices the engines alternate in")
    p.add_argument("--members", type=int, default=3, help="curiosity ensemble members (HRBTS Pendulum: 3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-sb3", action="store_true", help="skip Stable-Baselines3")
    p.add_argument("--no-curiosity", action="store_true", help="skip the SAC + curiosity engines")
    p.add_argument("--curiosity-thread", action="store_true",
                   help="also time SAC + curiosity with the ensemble stepped on a second thread (TrainLoop's "
                        "curiosity_thread: the same numbers; it needs a second idle core)")
    p.add_argument("--no-candidate", action="store_true",
                   help='skip the engines of our SAC with SACConfig(update="fast") (alone and with curiosity)')
    p.add_argument("--sbx-python", metavar="PYTHON",
                   help="a Python with sbx (SB3 in JAX) installed: after our engines, run benchmarks/sbx_peer.py "
                        "with it on the same cores; default: this Python if it can import sbx, else no sbx")
    p.add_argument("--keep-freed-memory", action="store_true",
                   help="raise glibc's mmap/trim thresholds for the whole process (helps SB3, which otherwise "
                        "page-faults its activations in afresh on every update; ours reuses its buffers)")
    p.add_argument("--update-reps", type=int, default=100, help="updates per trial of the update-only rate")
    p.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    p.add_argument("--device", default="cpu", help="cpu (default) or cuda: where every engine computes")
    p.add_argument("--record", metavar="FILE", help="also append the result as a row of this CSV file "
                                                    "(benchmarks/record.py; e.g. benchmarks/results.csv)")
    return p


def main(argv: list[str]) -> int:
    """Run the learner benchmark; print a table (or ``--json``). Returns the exit status."""
    args = _parser().parse_args(argv)
    if args.steps < args.rounds or args.rounds < 1 or args.threads < 1 or args.warmup < BATCH or args.update_reps < 1:
        print(f"need --rounds >= 1, --steps >= --rounds, --threads >= 1, --update-reps >= 1 and --warmup >= {BATCH}",
              file=sys.stderr)
        return 2
    try:
        device = str(resolve_device(args.device, "--device"))
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    malloc_tuned = keep_freed_memory() if args.keep_freed_memory else False
    torch.set_num_threads(args.threads)

    def ours(members: int = 0, update: str = "default", curiosity_thread: bool = False) -> OursEngine:
        return OursEngine(args.seed, args.precision, curiosity_members=members, device=device, update=update,
                          warmup=args.warmup, curiosity_thread=curiosity_thread)

    engines: dict[str, Any] = {"ours": ours()}
    if not args.no_curiosity:
        engines["ours+curiosity"] = ours(args.members)
        if args.curiosity_thread:
            engines["ours+curiosity-thread"] = ours(args.members, curiosity_thread=True)
    if not args.no_candidate:
        engines["ours-fast"] = ours(update="fast")
        if not args.no_curiosity:
            engines["ours-fast+curiosity"] = ours(args.members, update="fast")
    if not args.no_sb3:
        engines["sb3"] = SB3Engine(args.seed, args.warmup, device=device)
    for eng in engines.values():
        eng.warmup(args.warmup)

    timings = {name: Timing(name) for name in engines}
    slices = [args.steps // args.rounds + (1 if r < args.steps % args.rounds else 0) for r in range(args.rounds)]
    for n in slices:
        for name, eng in engines.items():
            _timed(timings[name], eng.run, n)

    peak = matmul_peak_gflops(device=device)
    step_peak = max(peak, product_peak_gflops(device, args.members))  # mm measured twice: keep the best
    ups = update_only_rate(engines["ours"], n=args.update_reps)
    flops = update_flops(3, 1, HIDDEN, BATCH)
    breakdown = {name: eng.step_ms(timings[name].steps) for name, eng in engines.items()
                 if isinstance(eng, OursEngine)}
    result = _result(args, timings, peak, ups, flops, malloc_tuned)
    result.update(_roofline(args, timings, step_peak, breakdown, device))
    result.update(_candidate_and_sbx(args, timings, device))
    print(json.dumps(_json_safe(result)) if args.json else table(result))
    if args.record:
        record.append(args.record, "learner", argv, _summary(result), _json_safe(result), device)
    return 0


def sbx_python(requested: str | None) -> str | None:
    """The Python that runs the sbx peer: ``requested``, else this one where it can import sbx, else None."""
    if requested:
        return requested
    import importlib.util

    return sys.executable if importlib.util.find_spec("sbx") is not None else None


def run_sbx(python: str, args: argparse.Namespace) -> dict[str, Any]:
    """Run ``benchmarks/sbx_peer.py`` with ``python`` on this process's cores; its JSON result, or
    ``{"sbx_error": ...}`` where it failed (a missing sbx is not an error of this benchmark)."""
    import subprocess
    from pathlib import Path

    script = Path(__file__).with_name("sbx_peer.py")
    cmd = [python, str(script), "--steps", str(args.steps), "--warmup", str(args.warmup), "--rounds",
           str(args.rounds), "--threads", str(args.threads), "--seed", str(args.seed)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    except OSError as err:
        return {"sbx_error": str(err)}
    lines = [line for line in done.stdout.splitlines() if line.startswith("{")]
    if done.returncode != 0 or not lines:
        return {"sbx_error": (done.stderr.strip().splitlines() or [f"exit status {done.returncode}"])[-1]}
    return dict(json.loads(lines[-1]))


def _candidate_and_sbx(args: argparse.Namespace, timings: dict[str, Timing], device: str) -> dict[str, Any]:
    """The candidate update's rates and ratios, every engine's CPU-time rate, and the sbx peer (CPU only)."""
    def rate(name: str, cpu: bool = False) -> float:
        t = timings.get(name)
        return math.nan if t is None else (t.cpu_steps_per_s if cpu else t.steps_per_s)

    out: dict[str, Any] = {
        "ours_fast_steps_per_s": rate("ours-fast"),
        "ours_fast_curiosity_steps_per_s": rate("ours-fast+curiosity"),
        "cpu_steps_per_s": {name: t.cpu_steps_per_s for name, t in timings.items()},
    }
    out["fast_speedup"] = out["ours_fast_steps_per_s"] / rate("ours")
    out["fast_ratio"] = out["ours_fast_steps_per_s"] / rate("sb3")
    out["fast_curiosity_ratio"] = out["ours_fast_curiosity_steps_per_s"] / rate("sb3")
    out["cpu_fast_speedup"] = rate("ours-fast", True) / rate("ours", True)
    out["cpu_fast_curiosity_ratio"] = rate("ours-fast+curiosity", True) / rate("sb3", True)
    python = sbx_python(args.sbx_python) if device == "cpu" else None
    sbx = run_sbx(python, args) if python else {"sbx_error": "sbx not importable (--sbx-python PYTHON)"}
    out.update(sbx)
    sbx_rate = float(sbx.get("sbx_steps_per_s", math.nan))
    sbx_cpu = float(sbx.get("sbx_cpu_steps_per_s", math.nan))
    out["sbx_ratio"] = rate("ours") / sbx_rate
    out["fast_sbx_ratio"] = out["ours_fast_steps_per_s"] / sbx_rate
    out["cpu_sbx_ratio"] = rate("ours", True) / sbx_cpu
    out["cpu_fast_sbx_ratio"] = rate("ours-fast", True) / sbx_cpu
    return out


def _summary(r: dict[str, Any]) -> str:
    """The headline numbers of a result in one line (the ``summary`` column of ``--record``)."""
    return (f"env steps/s: ours {r['ours_steps_per_s']:.1f}, ours+curiosity {r['ours_curiosity_steps_per_s']:.1f}, "
            f"SB3 {r['sb3_steps_per_s']:.1f} (ratio {r['ratio']:.2f}x); update {r['achieved_gflops']:.1f} GFLOP/s "
            f"of matmul peak {r['matmul_peak_gflops']:.1f}; {r['threads']} thread(s), {r['device']}")


def _json_safe(value: Any) -> Any:
    """NaN (an engine that was skipped) becomes null, so the output is strict JSON."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _result(args: argparse.Namespace, timings: dict[str, Timing], peak: float, ups: float, flops: int,
            malloc_tuned: bool) -> dict[str, Any]:
    import stable_baselines3

    ours = timings["ours"].steps_per_s
    sb3 = timings["sb3"].steps_per_s if "sb3" in timings else math.nan
    cur = timings["ours+curiosity"].steps_per_s if "ours+curiosity" in timings else math.nan
    threaded = timings["ours+curiosity-thread"].steps_per_s if "ours+curiosity-thread" in timings else math.nan
    return {
        "ours_steps_per_s": ours,
        "sb3_steps_per_s": sb3,
        "ratio": ours / sb3,
        "ours_curiosity_steps_per_s": cur,
        "curiosity_ratio": cur / sb3,
        "ours_curiosity_thread_steps_per_s": threaded,
        "curiosity_thread_speedup": threaded / cur,
        "update_only_per_s": ups,
        "update_gflop": flops / 1e9,
        "achieved_gflops": flops * ups / 1e9,
        "matmul_peak_gflops": peak,
        "curiosity_update_gflop": ensemble_update_flops(3, 1, HIDDEN, BATCH, args.members) / 1e9,
        "other_load_cores": {k: t.load.cores for k, t in timings.items()},
        "steps": args.steps, "warmup": args.warmup, "rounds": args.rounds, "threads": args.threads,
        "precision": args.precision, "members": args.members, "malloc_tuned": malloc_tuned,
        "torch": torch.__version__, "stable_baselines3": stable_baselines3.__version__,
        "cpu_count": os.cpu_count(),
    }


def _roofline(args: argparse.Namespace, timings: dict[str, Timing], step_peak: float,
              breakdown: dict[str, dict[str, float]], device: str) -> dict[str, Any]:
    """The step roofline: the matrix-product FLOPs of one whole env step (act, update; with
    curiosity also the score and the ensemble step) over (the measured peak x the measured step time)."""
    sac_step = update_flops(3, 1, HIDDEN, BATCH) + act_flops(3, 1, HIDDEN)
    cur_step = sac_step + ensemble_update_flops(3, 1, HIDDEN, BATCH, args.members) + score_flops(3, 1, HIDDEN,
                                                                                                  args.members)

    def roofline(name: str, flops: int) -> float:
        rate = timings[name].steps_per_s if name in timings else math.nan
        return flops * rate / (step_peak * 1e9)

    return {
        "step_gflop": sac_step / 1e9, "step_gflop_curiosity": cur_step / 1e9,
        "step_peak_gflops": step_peak,
        "step_roofline": roofline("ours", sac_step),
        "step_roofline_curiosity": roofline("ours+curiosity", cur_step),
        "step_ms_breakdown": breakdown.get("ours", {}),
        "step_ms_breakdown_curiosity": breakdown.get("ours+curiosity", {}),
        "targets": TARGETS, "device": device,
    }


def _candidate_lines(r: dict[str, Any]) -> list[str]:
    """The table's lines of the candidate update, the sbx peer and the CPU-time rates."""
    def g(key: str) -> float:
        return float(r.get(key, math.nan))

    sbx_note = f"; sbx: {r['sbx_error']}" if "sbx_error" in r else ""
    cpu = ", ".join(f"{k} {v:.1f}" for k, v in r.get("cpu_steps_per_s", {}).items())
    return [
        (f"update=fast: / default {g('fast_speedup'):.2f}x, / SB3 {g('fast_ratio'):.2f}x, + curiosity / SB3 "
         f"{g('fast_curiosity_ratio'):.2f}x; / sbx {g('fast_sbx_ratio'):.2f}x (default / sbx {g('sbx_ratio'):.2f}x)"
         + sbx_note),
        (f"per CPU second (steps/s): {cpu}, sbx {g('sbx_cpu_steps_per_s'):.1f}; fast / default "
         f"{g('cpu_fast_speedup'):.2f}x, fast / sbx {g('cpu_fast_sbx_ratio'):.2f}x, fast + curiosity / SB3 "
         f"{g('cpu_fast_curiosity_ratio'):.2f}x"),
    ]


def table(r: dict[str, Any]) -> str:
    """The human-readable report of a result (what the bench prints without ``--json``; gpu.sh prints it
    from a saved ``--json`` result with NaN for null)."""
    load = r["other_load_cores"]
    rows = [
        ("ours SAC", r["ours_steps_per_s"], load.get("ours", math.nan)),
        (f"ours SAC + curiosity ({r['members']} inverse)", r["ours_curiosity_steps_per_s"],
         load.get("ours+curiosity", math.nan)),
        ("ours SAC + curiosity, second thread", r.get("ours_curiosity_thread_steps_per_s", math.nan),
         load.get("ours+curiosity-thread", math.nan)),
        ("ours SAC, update=fast", r.get("ours_fast_steps_per_s", math.nan), load.get("ours-fast", math.nan)),
        ("ours SAC, update=fast + curiosity", r.get("ours_fast_curiosity_steps_per_s", math.nan),
         load.get("ours-fast+curiosity", math.nan)),
        ("Stable-Baselines3 SAC", r["sb3_steps_per_s"], load.get("sb3", math.nan)),
        ("sbx SAC (own process, after ours)", r.get("sbx_steps_per_s", math.nan), math.nan),
    ]
    lines = [
        (f"Pendulum-v1, [256,256], batch {BATCH}, lr {LR}, replay {CAPACITY}, {r['warmup']} warm-up + "
         f"{r['steps']} timed steps in {r['rounds']} alternating slices, torch {r['torch']}, "
         f"{r['threads']} thread(s), ours in {r['precision']}"),
        f"{'engine':<36} {'env steps/s':>12} {'ms/step':>9} {'other load (cores)':>19}",
    ]
    for name, rate, other in rows:
        lines.append(f"{name:<36} {rate:>12.1f} {1e3 / rate:>9.2f} {other:>19.2f}")
    if math.isfinite(r.get("curiosity_thread_speedup", math.nan)):
        lines.append(f"curiosity on a second thread / serial: {r['curiosity_thread_speedup']:.2f}x (the same numbers)")
    lines += [
        f"ratio ours / SB3: {r['ratio']:.2f}x   (ours + curiosity / SB3: {r['curiosity_ratio']:.2f}x)",
        *_candidate_lines(r),
        (f"update alone: {r['update_only_per_s']:.1f} updates/s x {r['update_gflop']:.3f} GFLOP = "
         f"{r['achieved_gflops']:.1f} GFLOP/s; float32 matmul 512x256x256 peak {r['matmul_peak_gflops']:.1f} "
         f"GFLOP/s ({100 * r['achieved_gflops'] / r['matmul_peak_gflops']:.0f} %)"),
        (f"step roofline: {r['step_roofline']:.2f} ({r['step_gflop']:.3f} GFLOP/step), with curiosity "
         f"{r['step_roofline_curiosity']:.2f} ({r['step_gflop_curiosity']:.3f} GFLOP/step); peak of the "
         f"512x256x256 products (mm, bmm) {r['step_peak_gflops']:.1f} GFLOP/s"),
    ]
    for key, label in (("step_ms_breakdown", "ours"), ("step_ms_breakdown_curiosity", "ours + curiosity")):
        if r.get(key):
            parts = ", ".join(f"{k} {v:.2f}" for k, v in r[key].items())
            lines.append(f"ms/step, {label}: {parts}")
    checks = []
    for key, target in r["targets"].items():
        value = r[key]
        verdict = "n/a" if not math.isfinite(value) else ("met" if value >= target else "not met")
        checks.append(f"{key} {value:.2f} >= {target} {verdict}")
    lines.append("targets: " + "; ".join(checks))
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
