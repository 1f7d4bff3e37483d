"""Issue 15, fault injection: a small sweep killed with SIGKILL at random moments and restarted each time
ends with exactly the results of an uninterrupted sweep, bit for bit, and leaves no checkpoint, lock or
temporary file behind.

Two buffers (FIFO and HRBTS, so the curiosity ensemble and the detector are in the checkpoints) x one
seed, the smoke profile at T = 600 with narrow networks, a checkpoint every 100 steps. The kill moments
are drawn from a seeded generator over the span of the uninterrupted sweep, so they fall before the first
checkpoint, between checkpoints, while a run stores its results and between the two runs.
"""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curiosity_replay.experiments.results import ResultsStore
from sweep_process import SWEEP_ENV, sweep_command

TINY = {"sac.hidden": [32, 32], "time_scale": 0.004}
KILLS = 4


def tiny_sweep(root: Path) -> list[str]:
    return sweep_command(root, ["fifo", "hrbts"], TINY, checkpoint_every=100)


def leftovers(root: Path) -> list[Path]:
    """Checkpoints, locks, checkpoint folders and temporaries still on disk."""
    found = list((root / ".checkpoints").iterdir()) if (root / ".checkpoints").is_dir() else []
    return found + [p for p in root.rglob(".*.tmp")]


@pytest.mark.slow
def test_sweep_killed_at_random_moments_ends_bit_identical(tmp_path):
    clean, killed = tmp_path / "clean", tmp_path / "killed"
    start = time.perf_counter()
    subprocess.run(tiny_sweep(clean), env=SWEEP_ENV, check=True, timeout=600)
    span = time.perf_counter() - start
    rng = np.random.default_rng(15)
    moments = np.sort(rng.uniform(0.5, 0.9 * span, KILLS))
    n_killed = 0
    for moment in moments:
        proc = subprocess.Popen(tiny_sweep(killed), env=SWEEP_ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            proc.wait(timeout=moment)
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            n_killed += 1
    assert n_killed >= 1, "no restart was killed: the test would check nothing"
    out = subprocess.run(tiny_sweep(killed), env=SWEEP_ENV, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr

    a, b = ResultsStore(clean), ResultsStore(killed)
    ia, ib = a.index(), b.index()
    assert len(ia) == len(ib) == 2 and sorted(ia["run_id"]) == sorted(ib["run_id"])
    assert sorted(p.name for p in killed.iterdir() if not p.name.startswith(".")) == sorted(ia["run_id"])
    for rid in ia["run_id"]:
        ra, rb = a.load(rid), b.load(rid)
        assert ra.tables == rb.tables
        for name in ra.tables:
            pd.testing.assert_frame_equal(ra.table(name), rb.table(name), check_exact=True)
            assert ra.meta["files"][name]["sha256"] == rb.meta["files"][name]["sha256"], (rid, name)
    assert leftovers(killed) == [] and leftovers(clean) == []
