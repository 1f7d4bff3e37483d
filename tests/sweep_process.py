"""A smoke-profile Pendulum prolonged sweep run as its own Python process, for the tests that kill, race
or restart sweeps (fault injection, concurrent sweeps, workers ending with their sweep)."""

from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Any

#: The environment of such a process: no progress bars on its stderr.
SWEEP_ENV = {**os.environ, "CURIOSITY_REPLAY_NO_PROGRESS": "1"}


def sweep_command(root: Path, buffers: list[str], overrides: dict[str, Any], *, workers: int = 1,
                  checkpoint_every: int | None = None) -> list[str]:
    """``python -c`` running seed 0 of ``buffers`` into the results folder ``root``; it prints the number
    of runs ``run_sweep`` returned as its last line."""
    code = ("from curiosity_replay.experiments.sweep import make_jobs, run_sweep; "
            f"jobs = make_jobs('pendulum', 'prolonged', {buffers!r}, [0], 'smoke', {str(root)!r}, "
            f"checkpoint_every={checkpoint_every!r}, overrides={overrides!r}); "
            f"print(len(run_sweep(jobs, workers={workers}, progress=False)))")
    return [sys.executable, "-c", code]
