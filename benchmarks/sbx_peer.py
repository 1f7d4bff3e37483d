"""The sbx peer of the learner benchmark: ``sbx.SAC`` (Stable-Baselines3 in JAX) on ``Pendulum-v1`` with the
learner benchmark's configuration, run in its own process by a Python that has sbx installed.

sbx is an optional extra (it pulls in JAX, Flax and Optax), never a dependency of the library, so this file
imports nothing from the project: ``benchmarks/learner.py`` runs it as a script through ``--sbx-python``
after its own engines, on the same cores, and reads the one JSON line it prints. The settings are the
benchmark's: [256, 256] networks, batch 512, lr 3e-4, a replay of 20 000, ``--warmup`` uniform-random steps,
then one gradient step per env step; the ``--steps`` timed steps run in ``--rounds`` slices, as the
benchmark's own engines do. JIT compilation happens in the first slice after the warm-up, which this script
runs untimed (``--compile-steps``).

Usage: ``SBX_PYTHON benchmarks/sbx_peer.py [--steps 1500] [--warmup 1024] [--rounds 3] [--threads 1] [--seed 0]``
prints ``{"sbx_steps_per_s": ..., "sbx_cpu_steps_per_s": ..., "sbx": version, "jax": version, ...}``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--steps", type=int, default=1500, help="timed env steps after the warm-up")
    p.add_argument("--warmup", type=int, default=1024, help="uniform-random steps before learning starts")
    p.add_argument("--compile-steps", type=int, default=50, help="untimed learning steps that trigger the JIT")
    p.add_argument("--rounds", type=int, default=3, help="slices the timed steps are split into")
    p.add_argument("--threads", type=int, default=1, help="XLA CPU threads (1: no intra-op thread pool)")
    p.add_argument("--seed", type=int, default=0)
    return p


def main(argv: list[str]) -> int:
    """Train sbx.SAC for warm-up + compile + ``--steps`` steps; print one JSON line with its rates."""
    args = _parser().parse_args(argv)
    os.environ.setdefault("JAX_PLATFORMS", "cpu")
    if args.threads == 1:  # before jax is imported: XLA reads its flags once
        os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " --xla_cpu_multi_thread_eigen=false "
                                   "intra_op_parallelism_threads=1").strip()
    import gymnasium as gym
    import jax
    import sbx

    model = sbx.SAC("MlpPolicy", gym.make("Pendulum-v1"), learning_rate=3e-4, buffer_size=20_000,
                    learning_starts=args.warmup, batch_size=512, train_freq=1, gradient_steps=1,
                    policy_kwargs={"net_arch": [256, 256]}, seed=args.seed, verbose=0)
    model.learn(total_timesteps=args.warmup + args.compile_steps, reset_num_timesteps=False)
    slices = [args.steps // args.rounds + (1 if r < args.steps % args.rounds else 0) for r in range(args.rounds)]
    wall = cpu = 0.0
    for n in slices:
        c0, t0 = time.process_time(), time.perf_counter()
        model.learn(total_timesteps=n, reset_num_timesteps=False)
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
    print(json.dumps({"sbx_steps_per_s": args.steps / wall, "sbx_cpu_steps_per_s": args.steps / cpu,
                      "sbx": sbx.__version__, "jax": jax.__version__, "steps": args.steps, "threads": args.threads,
                      "affinity": sorted(os.sched_getaffinity(0))}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
