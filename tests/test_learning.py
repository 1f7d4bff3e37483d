"""SAC learns stationary Pendulum (SPEC §3.10, §4.1): a slow end-to-end check of the whole learner.

Pendulum-v1 at length 1.0 with ``action_limit=2.0`` (SPEC §2 f's alternative; SPEC §4.7 measured about
−165 within 12 000 steps). The deterministic evaluation return (mean of 10 episodes) must reach −250
within 15 000 env steps for at least 3 of 4 seeds. Seeds run as 2 parallel subprocesses with one torch
thread each; a seed stops at its first evaluation (every 1000 steps) at or above the threshold, and the
test stops as soon as the outcome is decided. The loop is the library's
(:func:`curiosity_replay.experiments.learning.learn_pendulum`, SAC + the ``fifo`` buffer); on 2026-12-25
seeds 0-2 reached the threshold after 3 000, 4 000 and 4 000 steps, which decided it (142 s on the 2-core VM
beside two training runs). Each seed's budget is CPU time (``RLIMIT_CPU``), not wall-clock time, so that the test
decides the same on a machine whose cores are busy with other work; a wall-clock limit remains only
against a child that hangs without using CPU.

The fast tests below check the loop's early stop, determinism and argument errors in seconds.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from curiosity_replay.experiments.learning import learn_pendulum

SEEDS = (0, 1, 2, 3)
NEEDED = 3
THRESHOLD = -250.0
MAX_STEPS = 15_000
#: CPU seconds of one seed (15 000 steps take about 300 s on the 2-core VM; SIGXCPU past the limit).
CPU_LIMIT_S = 1200
#: Wall-clock seconds of the whole test: only a hang (a child that uses no CPU), never a loaded machine, is
#: meant to reach it; the children write to files, so a full pipe cannot stall one.
HANG_S = 2 * 3600

_CHILD = f"""
import json, resource, sys
hard = resource.getrlimit(resource.RLIMIT_CPU)[1]
soft = {CPU_LIMIT_S} if hard == resource.RLIM_INFINITY else min({CPU_LIMIT_S}, hard)
resource.setrlimit(resource.RLIMIT_CPU, (soft, hard))  # SIGXCPU at the soft limit
resource.setrlimit(resource.RLIMIT_CORE, (0, resource.getrlimit(resource.RLIMIT_CORE)[1]))  # and no core file
from curiosity_replay.experiments.learning import learn_pendulum
r = learn_pendulum(int(sys.argv[1]), total_steps={MAX_STEPS}, action_limit=2.0, eval_every=1000,
                   eval_episodes=10, stop_at={THRESHOLD}, threads=1)
print(json.dumps(r))
"""


def test_a_run_stops_at_its_first_evaluation_at_or_above_the_threshold() -> None:
    r = learn_pendulum(0, total_steps=900, eval_every=300, eval_episodes=2, stop_at=-1e9, threads=1)
    assert r["reached_at"] == 300 and r["steps"] == 300 and len(r["evals"]) == 1
    assert r["best"] == r["evals"][0][1] < 0
    json.dumps(r, allow_nan=False)  # plain, strict JSON (gpu.sh writes it)


def test_the_same_seed_learns_the_same_and_another_seed_differently() -> None:
    """540 steps: 29 SAC updates from the FIFO buffer (updates start at 512 stored transitions)."""
    kw = {"total_steps": 540, "eval_every": 270, "eval_episodes": 2, "threads": 1}
    a, b, c = learn_pendulum(3, **kw), learn_pendulum(3, **kw), learn_pendulum(4, **kw)
    assert a["evals"] == b["evals"] and [s for s, _ in a["evals"]] == [270, 540]
    assert a["evals"][1] != c["evals"][1]
    assert a["reached_at"] is None and a["steps"] == 540


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"total_steps": 0}, "total_steps must be an integer >= 1"),
    ({"eval_every": 2.5}, "eval_every must be an integer >= 1"),
    ({"eval_episodes": True}, "eval_episodes must be an integer >= 1"),
    ({"stop_at": float("nan")}, "stop_at must be a finite number; got nan; or None"),
    ({"length": -1.0}, "pendulum length l"),
])
def test_bad_arguments_fail_before_training_with_a_clear_message(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        learn_pendulum(0, **kwargs)  # type: ignore[arg-type]


def _start(seed: int, folder: Path) -> subprocess.Popen[str]:
    """Seed ``seed`` as a child process writing ``folder/<seed>.out`` and ``folder/<seed>.err``."""
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    with open(folder / f"{seed}.out", "w") as out, open(folder / f"{seed}.err", "w") as err:
        return subprocess.Popen([sys.executable, "-c", _CHILD, str(seed)], stdout=out, stderr=err, text=True,
                                env=env)


@pytest.mark.slow
def test_sac_learns_stationary_pendulum_for_3_of_4_seeds(tmp_path: Path) -> None:
    t0 = time.perf_counter()
    pending = list(SEEDS)
    running: dict[int, subprocess.Popen[str]] = {}
    results: dict[int, dict[str, object]] = {}
    passed = failed = 0
    try:
        while (pending or running) and passed < NEEDED and failed <= len(SEEDS) - NEEDED:
            while pending and len(running) < 2:
                seed = pending.pop(0)
                running[seed] = _start(seed, tmp_path)
            time.sleep(0.5)
            for seed, proc in list(running.items()):
                if proc.poll() is None:
                    assert time.perf_counter() - t0 < HANG_S, f"seed {seed} still running after {HANG_S} s"
                    continue
                del running[seed]
                assert proc.returncode != -signal.SIGXCPU, f"seed {seed} used more than {CPU_LIMIT_S} s of CPU"
                err = (tmp_path / f"{seed}.err").read_text()
                assert proc.returncode == 0, f"seed {seed} crashed:\n{err[-3000:]}"
                results[seed] = json.loads((tmp_path / f"{seed}.out").read_text().strip().splitlines()[-1])
                if results[seed]["reached_at"] is not None:
                    passed += 1
                else:
                    failed += 1
    finally:
        for proc in running.values():  # outcome decided: the rest cannot change it
            proc.kill()
            proc.wait()
    summary = {s: (r["reached_at"], round(float(r["best"]), 1), round(float(r["wall_s"]), 1))
               for s, r in results.items()}
    print(f"\nseed: (step reaching {THRESHOLD}, best eval return, wall s) = {summary}; "
          f"total {time.perf_counter() - t0:.0f} s")
    assert passed >= NEEDED, f"only {passed} seeds reached {THRESHOLD} within {MAX_STEPS} steps: {results}"
