"""Wall time of one Pendulum prolonged HRBTS run at the quick and paper profiles, extrapolated.

Times the 1024 warm-up steps and 2 500 training steps (evaluation excluded), and one evaluation, then
extrapolates to the full run: warm-up + (T - 1024) / rate + (T / eval_interval + 1) * evaluation.
Usage: .venv/bin/python paper/checks/walltime_pendulum.py   (about 4 minutes on one core)
"""

from __future__ import annotations

import tempfile
import time

import torch

from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment, RunSpec

TIMED = 2500


def main() -> None:
    torch.set_num_threads(1)
    torch.use_deterministic_algorithms(True)
    for profile in ("quick", "paper"):
        exp = Experiment(RunSpec("pendulum", "prolonged", "hrbts", 0, profile), ResultsStore(tempfile.mkdtemp()))
        cfg = exp.cfg
        start = time.perf_counter()
        exp.evaluate(0)
        eval_s = time.perf_counter() - start
        interval = cfg.eval_interval
        object.__setattr__(cfg, "eval_interval", 10**9)  # keep evaluation out of the timed steps
        start = time.perf_counter()
        for _ in range(cfg.warmup_steps):
            exp.step()
        warm_s = time.perf_counter() - start
        start = time.perf_counter()
        for _ in range(TIMED):
            exp.step()
        rate = TIMED / (time.perf_counter() - start)
        n_evals = cfg.total_steps // interval + 1
        total = warm_s + (cfg.total_steps - cfg.warmup_steps) / rate + n_evals * eval_s
        print(f"{profile}: T={cfg.total_steps}, {rate:.1f} train steps/s, {n_evals} evaluations of "
              f"{eval_s:.2f} s -> about {total / 60:.1f} min")


if __name__ == "__main__":
    main()
