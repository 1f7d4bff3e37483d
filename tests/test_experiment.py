"""End-to-end runs at the smoke profile: every combination the paper uses, resume after a kill, Ray.

These are real runs (MuJoCo, Meta-World, SAC updates, curiosity, detector); the smoke profile only
makes them short. Their numbers mean nothing; what is checked is that the pipeline completes, logs
what the figures need, and is deterministic.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import RunSpec, run_experiment
from curiosity_replay.experiments.sweep import make_jobs, run_sweep
from curiosity_replay.tasks.schedules import SETTINGS_BY_ENV

PAPER_GRID = [(env, setting) for env, settings in SETTINGS_BY_ENV.items() for setting in settings]
ENV = {**os.environ, "CURIOSITY_REPLAY_NO_PROGRESS": "1"}


def assert_same_results(store_a: ResultsStore, store_b: ResultsStore, rid: str) -> None:
    a, b = store_a.load(rid), store_b.load(rid)
    assert a.tables == b.tables
    assert a.meta["config"] == b.meta["config"]
    for name in a.tables:
        pd.testing.assert_frame_equal(a.table(name), b.table(name), check_exact=True)


@pytest.fixture(scope="module")
def smoke_grid(smoke_results):
    """Every (env, setting, buffer) the paper runs, seed 0, on the local pool with 2 workers."""
    root = smoke_results
    jobs = [job for env, setting in PAPER_GRID
            for job in make_jobs(env, setting, PAPER_BUFFERS, [0], "smoke", root)]
    start = time.perf_counter()
    summaries = run_sweep(jobs, workers=2, progress=False)
    print(f"\nsmoke grid: {len(jobs)} runs in {time.perf_counter() - start:.0f} s on 2 workers")
    return root, jobs, summaries


@pytest.mark.slow
def test_every_paper_combination_completes_and_logs_what_figures_need(smoke_grid):
    root, jobs, summaries = smoke_grid
    assert len(summaries) == len(jobs) == len(PAPER_GRID) * len(PAPER_BUFFERS) == 40
    store = ResultsStore(root)
    assert {job.spec().run_id() for job in jobs} <= set(store.index()["run_id"])  # the notebooks' runs beside
    for job in jobs:
        run = store.load(job.spec().run_id())
        cfg = run.meta["config"]
        ev = run.table("eval")
        eval_times = sorted(set(ev["step"]))
        assert eval_times[0] == 0 and eval_times[-1] == cfg["total_steps"]
        assert len(ev) == len(eval_times) * 3 * cfg["eval_episodes"]
        assert np.isfinite(ev["return"]).all()
        comp = run.table("composition")
        last = comp[comp.step == cfg["total_steps"]]
        stored = last["count"].sum()
        if job.buffer in ("fifo", "hrb", "hcb"):
            assert stored == min(cfg["total_steps"], cfg["buffer_size"])
        else:  # MTR rounds to n_sub equal sub-buffers; T sub-reservoirs hold T·(C_r // T) (SPEC §3.4, §3.8)
            assert cfg["buffer_size"] - 20 <= stored <= cfg["buffer_size"]
        assert set(cfg["snapshot_times"]) - {0} <= set(comp["step"])  # an empty buffer has no rows at 0
        assert len(run.table("sac")) >= 1
        if job.buffer in ("hrbts", "hcb"):
            cur = run.table("curiosity")
            assert len(cur) == cfg["total_steps"] and np.isfinite(cur["curiosity"]).all()
        if job.buffer == "hrbts":
            det = run.table("detector")
            assert len(det) == cfg["total_steps"] - cfg["buffer_size"] * 5 // 100
            assert {"mean", "std", "snr", "candidate", "boundary", "step", "env_time"} <= set(det.columns)
        assert run.meta["provenance"]["packages"]["torch"].startswith("2.13.0")


@pytest.mark.slow
def test_sweep_skips_finished_runs(smoke_grid):
    root, jobs, _ = smoke_grid
    again = run_sweep(jobs[:3], workers=2, progress=False)
    assert all(s.get("skipped") for s in again)


@pytest.mark.slow
def test_killed_run_resumes_bit_identical_also_with_the_curiosity_thread(tmp_path):
    args = [sys.executable, "-m", "curiosity_replay", "run", "--env", "pendulum", "--setting", "prolonged",
            "--buffer", "hrbts", "--seed", "3", "--profile", "smoke"]
    straight, resumed = tmp_path / "straight", tmp_path / "resumed"
    subprocess.run([*args, "--results", str(straight)], env=ENV, check=True, capture_output=True)

    rid = RunSpec("pendulum", "prolonged", "hrbts", 3, "smoke").run_id()
    checkpoint = ResultsStore(resumed).checkpoint_dir(rid) / "checkpoint.pt"
    proc = subprocess.Popen([*args, "--results", str(resumed), "--checkpoint-every", "400"], env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while not checkpoint.exists() and proc.poll() is None and time.time() < deadline:
        time.sleep(0.05)
    assert checkpoint.exists(), "the run never wrote a checkpoint"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert not ResultsStore(resumed).is_complete(rid)
    # The resumed half steps the ensemble on a second thread: the same numbers as the serial loop.
    out = subprocess.run([*args, "--results", str(resumed), "--checkpoint-every", "400", "--curiosity-thread"],
                         env=ENV, check=True, capture_output=True, text=True)
    assert rid in out.stdout
    assert not checkpoint.exists()  # removed once the run completed
    assert_same_results(ResultsStore(straight), ResultsStore(resumed), rid)


@pytest.mark.slow
def test_ray_sweep_equals_local_pool(smoke_grid, tmp_path):
    pytest.importorskip("ray")
    root, _, _ = smoke_grid
    jobs = make_jobs("pendulum", "prolonged", ["hrb", "fifo"], [0], "smoke", tmp_path)
    summaries = run_sweep(jobs, workers=2, executor="ray", progress=False)
    assert len(summaries) == 2 and not any(s.get("skipped") for s in summaries)
    for job in jobs:
        assert_same_results(ResultsStore(root), ResultsStore(tmp_path), job.spec().run_id())


def test_unknown_names_fail_before_any_work(tmp_path):
    with pytest.raises(ValueError, match="pendulum"):
        make_jobs("cartpole", "prolonged", ["hrb"], [0], "smoke", tmp_path)
    with pytest.raises(ValueError, match="prolonged"):
        make_jobs("walker2d", "sine", ["hrb"], [0], "smoke", tmp_path)
    with pytest.raises(ValueError, match="smoke"):
        make_jobs("pendulum", "prolonged", ["hrb"], [0], "tiny", tmp_path)
    with pytest.raises(ValueError, match="unknown buffer"):
        RunSpec("pendulum", "prolonged", "lifo", 0)
    assert not any(Path(tmp_path).iterdir())


def test_float_and_bool_seeds_are_refused_not_truncated(tmp_path):
    for bad in (0.5, 1.9, True, np.float64(2.0)):
        message = rf"seed must be an integer in \[0, 4294967295\]; got {re.escape(repr(bad))}"
        with pytest.raises(ValueError, match=message):
            make_jobs("pendulum", "prolonged", ["fifo"], [0, bad], "smoke", tmp_path)
        with pytest.raises(ValueError, match=message):
            run_experiment("pendulum", "prolonged", "fifo", bad, "smoke", results=tmp_path, progress=False)
    jobs = make_jobs("pendulum", "prolonged", ["fifo", "hrb"], iter(np.arange(2)), "smoke", tmp_path)
    assert [(j.buffer, j.seed) for j in jobs] == [("fifo", 0), ("fifo", 1), ("hrb", 0), ("hrb", 1)]
    assert {type(j.seed) for j in jobs} == {int}
    assert not any(Path(tmp_path).iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("buffer", ["oracle", "hcb_ts"])
def test_variant_buffers_run_end_to_end(buffer, tmp_path):
    from curiosity_replay.experiments.runner import run_experiment

    run = run_experiment("pendulum", "prolonged", buffer, 0, "smoke", results=tmp_path, progress=False)
    bounds = run.table("boundaries")
    assert {"offer_index", "step", "env_time", "n_subreservoirs"} <= set(bounds.columns)
    if buffer == "oracle":  # the true change points, seen when they leave the front
        assert bounds["step"].tolist() == list(run.meta["config"]["change_points"][1:])
        assert "detector" not in run.tables
    else:
        assert "detector" in run.tables and "curiosity" in run.tables
