"""The heartbeat of a training run (``progress.json``) and ``python -m curiosity_replay status``.

Real (tiny) smoke runs: one finished, one killed after its first checkpoint; the live holder of a lock is
this test process itself, and a dead holder is a child process that has exited.
"""

from __future__ import annotations

import json
import platform
import subprocess
import sys

import pytest

from curiosity_replay.experiments.cli import main
from curiosity_replay.experiments.results import ResultsStore, StoredRun
from curiosity_replay.experiments.runner import Experiment, RunSpec, run_experiment
from curiosity_replay.experiments.status import (
    HEARTBEAT_S,
    PROGRESS_NAME,
    RATE_WINDOW_S,
    SILENT_S,
    Heartbeat,
    folder_status,
    format_status,
    last_live_step,
    read_progress,
)

TINY = {"sac.hidden": (32, 32), "time_scale": 0.004}


class Clock:
    def __init__(self, now: float = 1000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_heartbeat_writes_at_most_every_interval_and_at_each_checkpoint(tmp_path):
    clock, path = Clock(), tmp_path / "run" / PROGRESS_NAME
    beat = Heartbeat(path, "abc", "pendulum/prolonged/fifo/seed0/paper", 150_000, 5_000, resumed=True, clock=clock)
    first = read_progress(path)
    assert first["step"] == 5_000 and first["checkpoint_step"] == 5_000 and first["steps_per_s"] is None
    clock.now += HEARTBEAT_S / 2
    beat.beat(5_500)
    assert read_progress(path)["step"] == 5_000, "written again before the interval passed"
    clock.now += HEARTBEAT_S / 2
    beat.beat(6_000)
    rec = read_progress(path)
    assert rec["step"] == 6_000 and rec["steps_per_s"] == pytest.approx(1_000 / HEARTBEAT_S)
    clock.now += 1
    beat.beat(6_100, checkpoint=True)
    assert read_progress(path)["checkpoint_step"] == 6_100
    assert rec["label"] == "pendulum/prolonged/fifo/seed0/paper" and rec["total_steps"] == 150_000


def test_heartbeat_speed_follows_the_last_minutes_not_the_fast_warm_up(tmp_path):
    clock, path = Clock(), tmp_path / PROGRESS_NAME
    beat = Heartbeat(path, "abc", "lbl", 150_000, 0, resumed=False, clock=clock)
    step = 0
    for _ in range(int(RATE_WINDOW_S / HEARTBEAT_S)):  # warm-up: 100 steps/s for one window
        clock.now += HEARTBEAT_S
        step += int(100 * HEARTBEAT_S)
        beat.beat(step)
    assert read_progress(path)["steps_per_s"] == pytest.approx(100.0)
    for _ in range(2 * int(RATE_WINDOW_S / HEARTBEAT_S)):  # then 20 steps/s for two windows
        clock.now += HEARTBEAT_S
        step += int(20 * HEARTBEAT_S)
        beat.beat(step)
    assert read_progress(path)["steps_per_s"] == pytest.approx(20.0), "the warm-up still weighs on the speed"


def test_heartbeat_survives_a_folder_it_cannot_write(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    Heartbeat(blocker / PROGRESS_NAME, "abc", "x", 10, 0, resumed=False).beat(5, force=True)  # no raise


def test_damaged_progress_file_and_csv_tail_read_as_data(tmp_path):
    (tmp_path / "p.json").write_text("[1, 2")
    assert read_progress(tmp_path / "p.json") == {}
    (tmp_path / "list.json").write_text("[1, 2]")
    assert read_progress(tmp_path / "list.json") == {}
    csv = tmp_path / "live.csv"
    csv.write_text("step,tag,value\n200,train/episode_return,-1.5\n400,train/episode_return,-2.0\n40")
    assert last_live_step(csv) == 40  # a row being written still names a step already reached
    csv.write_text("step,tag,value\n")
    assert last_live_step(csv) is None
    assert last_live_step(tmp_path / "missing.csv") is None


def test_run_of_an_older_version_without_heartbeat_or_checkpoint(tmp_path):
    (tmp_path / "0123456789abcdef").mkdir()
    (tmp_path / "0123456789abcdef" / "live.csv").write_text("step,tag,value\n800,train/episode_return,-3.0\n")
    (tmp_path / "tensorboard").mkdir()  # not a run
    finished, (s,) = folder_status(tmp_path)
    assert finished == [] and (s.label, s.step, s.total_steps, s.state) == (None, 800, None, "not resumable")
    assert "(label unknown: no heartbeat): step 800; not resumable: no checkpoint" in format_status(
        tmp_path, finished, [s])


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    """A results folder with one finished run and one killed after its first checkpoint."""
    root = tmp_path_factory.mktemp("status")
    run_experiment("pendulum", "prolonged", "fifo", 0, "smoke", results=root, overrides=TINY, progress=False)
    spec = RunSpec("pendulum", "prolonged", "fifo", 1, "smoke", tuple(sorted(TINY.items())))
    save, step, saved = Experiment.save_checkpoint, Experiment.step, []

    def save_and_note(self):
        save(self)
        saved.append(self.t)

    def step_until_killed(self):  # killed 50 steps after the first checkpoint
        if saved and self.t >= saved[0] + 50:
            raise KeyboardInterrupt
        return step(self)

    Experiment.save_checkpoint, Experiment.step = save_and_note, step_until_killed
    try:
        with pytest.raises(KeyboardInterrupt):
            Experiment(spec, ResultsStore(root)).run(checkpoint_every=100, progress=False)
    finally:
        Experiment.save_checkpoint, Experiment.step = save, step
    return root, spec.run_id(), saved[0]


def test_finished_and_interrupted_runs(folder):
    root, killed, checkpoint_t = folder
    finished, unfinished = folder_status(root)
    assert [r.meta["seed"] for r in finished] == [0]
    assert read_progress(finished[0].path / PROGRESS_NAME)["step"] == finished[0].meta["config"]["total_steps"]
    (s,) = unfinished
    assert (s.run_id, s.state, s.label) == (killed, "interrupted", "pendulum/prolonged/fifo/seed1/smoke")
    assert s.checkpoint_step == checkpoint_t and s.step == checkpoint_t + 50, "the last step it reached"
    assert s.total_steps == 600 and s.eta_s is None
    text = format_status(root, finished, unfinished)
    assert "finished pendulum/prolonged/smoke: fifo 1" in text
    assert f"{killed} pendulum/prolonged/fifo/seed1/smoke: step {checkpoint_t + 50:,}/600" in text
    assert f"interrupted: the same command resumes it from step {checkpoint_t:,}" in text


def test_finished_runs_are_counted_in_the_papers_buffer_order(tmp_path):
    meta = {"env": "pendulum", "setting": "prolonged", "profile": "paper"}
    runs = [StoredRun(tmp_path, {**meta, "buffer": b}) for b in ("mtr", "hcb", "fifo", "custom", "hrbts", "hcb")]
    text = format_status(tmp_path, runs, [])
    assert "finished pendulum/prolonged/paper: fifo 1, mtr 1, hrbts 1, hcb 2, custom 1 (runs per buffer)" in text


def test_live_holder_is_training_with_time_left_and_a_dead_one_is_not(folder, tmp_path):
    root, killed, _ = folder
    store, clock = ResultsStore(root), Clock()
    with store.lock(killed):  # this process "trains" it
        beat = Heartbeat(store.run_dir(killed) / PROGRESS_NAME, killed, "lbl", 600, 100, resumed=True, clock=clock)
        clock.now += 10
        beat.beat(300, force=True)
        (s,) = folder_status(root, clock)[1]
        assert s.state == "training" and s.steps_per_s == pytest.approx(20.0) and s.eta_s == pytest.approx(15.0)
        clock.now += SILENT_S + 60
        (s,) = folder_status(root, clock)[1]
        assert "no heartbeat for" in s.detail
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    lock = store.lock(killed).path
    lock.write_text(json.dumps({"pid": int(dead.stdout), "host": platform.node(), "start": "0", "time": 0.0}))
    try:
        (s,) = folder_status(root)[1]
        assert s.state == "interrupted", "a lock whose process is dead does not count as training"
    finally:
        lock.unlink()


def test_status_command(folder, capsys, tmp_path):
    root, killed, _ = folder
    assert main(["status", "--results", str(root)]) == 0
    out = capsys.readouterr().out
    assert "1 finished, 1 unfinished" in out and killed in out
    with pytest.raises(SystemExit) as exit_info:
        main(["status", "--results", str(tmp_path / "nowhere")])
    assert exit_info.value.code == 2
    assert "does not exist" in capsys.readouterr().err


def test_sweep_bar_notes_the_runs_in_training_and_each_finished_one(tmp_path, capsys):
    from curiosity_replay.experiments.sweep import TrainingNote, job_run_id, make_jobs, run_sweep

    jobs = make_jobs("pendulum", "prolonged", ["fifo", "mtr"], [0], "smoke", tmp_path, overrides=TINY)
    store, rid = ResultsStore(tmp_path), job_run_id(jobs[0])
    note = TrainingNote(object(), jobs, every=3600)  # a bar that is never drawn: text() is called here
    try:
        assert note.text() == "", "nothing trains yet"
        with store.lock(rid):
            clock = Clock()
            beat = Heartbeat(store.run_dir(rid) / PROGRESS_NAME, rid, "lbl", 600, 0, resumed=False, clock=clock)
            clock.now += 10
            beat.beat(300, force=True)
            assert note.text() == "fifo/seed0 50% 30 steps/s, 0 min left"
    finally:
        note.close()
    summaries = run_sweep(jobs, workers=1, progress=True)
    err = capsys.readouterr().err
    assert len(summaries) == 2 and all(f"{s['label']}: done in" in err for s in summaries)


def test_a_resumed_run_records_which_process_trained_which_steps(tmp_path, monkeypatch):
    """provenance.segments: one entry per training process (steps, commit, CPU, wall time)."""
    from curiosity_paper.context import training_commits
    from curiosity_replay.experiments.runner import _segments_from_state

    spec = RunSpec("pendulum", "prolonged", "fifo", 0, "smoke", tuple(sorted(TINY.items())))
    store, step, saved = ResultsStore(tmp_path), Experiment.step, []

    def step_until_killed(self):
        if self.t == 300 and not saved:
            saved.append(self.t)
            raise KeyboardInterrupt
        return step(self)

    Experiment.step = step_until_killed
    try:
        with pytest.raises(KeyboardInterrupt):
            Experiment(spec, store).run(checkpoint_every=100, progress=False)
    finally:
        Experiment.step = step
    # The second process starts from commit "a..."; the checkout's HEAD then moves to "b..." before it stores.
    from curiosity_replay.experiments import results, runner

    monkeypatch.setattr(runner, "git_commit", lambda: "a" * 40)
    monkeypatch.setattr(results, "git_commit", lambda: "b" * 40)
    meta = Experiment(spec, store).run(checkpoint_every=100, progress=False).meta
    segs = meta["provenance"]["segments"]
    assert [(s["from_step"], s["to_step"]) for s in segs] == [(0, 200), (200, 600)], "checkpoint at 200, resumed"
    assert all(s["cpu"] and s["git_commit"] for s in segs) and meta["provenance"]["cpu"] == segs[0]["cpu"]
    assert sum(s["wall_s"] for s in segs) == pytest.approx(meta["wall_time_s"], abs=0.01)
    assert meta["provenance"]["git_commit"] == segs[-1]["git_commit"] == "a" * 40, "the storing process's start"
    assert segs[0]["git_commit"] not in ("a" * 40, "b" * 40)
    assert training_commits(meta) == {meta["provenance"]["git_commit"]} | {s["git_commit"] for s in segs}
    old = _segments_from_state(None, 4_000, 12.5)  # a checkpoint of a version without segments
    assert [(s["from_step"], s["to_step"], s["git_commit"]) for s in old] == [(0, 4_000, "unknown")]
    for bad in ({"from_step": 0}, [{"from_step": 0}], [{**old[0], "to_step": 5_000}], [{**old[0], "cpu": 3}]):
        with pytest.raises(ValueError, match="segments"):
            _segments_from_state(bad, 4_000, 12.5)


@pytest.mark.parametrize("command", ["status", "compact"])
def test_a_results_folder_that_is_missing_or_a_file_is_refused(command, capsys, tmp_path):
    # compact used to report "0 runs ... 0.00 MB" and succeed on a wrong --results.
    afile = tmp_path / "afile"
    afile.write_text("x")
    for root, says in ((tmp_path / "nowhere", "does not exist"), (afile, "exists but is not a directory")):
        with pytest.raises(SystemExit) as exit_info:
            main([command, "--results", str(root)])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert err.startswith(f"error: results folder {root} {says}; pass the --results folder")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] and afile.read_text() == "x"
