"""A sweep's training workers end with the sweep that started them (``sweep._end_with_parent``).

Without that, a worker of a sweep ended by SIGTERM or SIGKILL trains its run to the end, hours later,
holding the run's lock, and the next sweep skips the run as one in training.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from curiosity_replay.experiments.results import ResultsStore
from sweep_process import SWEEP_ENV, sweep_command

#: 6 000 steps of a small SAC per run: several seconds of training, so that both are still running when the
#: sweep is killed, and short enough to be finished by a second sweep.
OVERRIDES = {"sac.hidden": [32, 32], "time_scale": 0.04}


def two_worker_sweep(root: Path) -> list[str]:
    return sweep_command(root, ["fifo", "mtr"], OVERRIDES, workers=2, checkpoint_every=500)


def lock_holders(root: Path) -> list[int]:
    """The pids written in the run locks present now (a lock being written reads as absent)."""
    pids = []
    for lock in (root / ".checkpoints").glob("*.lock") if (root / ".checkpoints").is_dir() else []:
        try:
            pids.append(int(json.loads(lock.read_text())["pid"]))
        except (OSError, ValueError, KeyError):
            continue
    return pids


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, which has exited and waits to be reaped, counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def wait_until(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:.0f} s waiting until {what}")
        time.sleep(0.2)


@pytest.mark.slow
@pytest.mark.parametrize("how", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_workers_of_a_killed_sweep_stop_and_the_next_sweep_finishes_their_runs(tmp_path, how):
    sweep = subprocess.Popen(two_worker_sweep(tmp_path), env=SWEEP_ENV, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    workers: list[int] = []
    try:
        wait_until(lambda: len(lock_holders(tmp_path)) == 2 or sweep.poll() is not None, 240,
                   "both runs hold their locks")
        assert sweep.poll() is None, "the sweep ended before it could be killed: " + sweep.stderr.read()
        workers = lock_holders(tmp_path)
        assert sweep.pid not in workers and all(alive(pid) for pid in workers)
        sweep.send_signal(how)
        wait_until(lambda: not any(alive(pid) for pid in workers), 60, f"the workers {workers} exit")
        stderr = sweep.stderr.read()  # complete once every writer (the sweep and its workers) has exited
    finally:
        sweep.kill()
        sweep.wait()
        for pid in workers:  # after a failure: leave no orphan training beside the other tests
            if alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert stderr.count("the sweep that started it exited; stopping") == 2, stderr
    store = ResultsStore(tmp_path)
    assert store.index().empty, "a run finished although its worker was stopped"

    again = subprocess.run(two_worker_sweep(tmp_path), env=SWEEP_ENV, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0, again.stderr
    assert len(store.index()) == 2
    assert not list((tmp_path / ".checkpoints").iterdir()), "a lock or checkpoint was left behind"

