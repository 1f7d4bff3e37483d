"""Live logging (curiosity_replay.experiments.livelog): the CSV stream of a smoke run, TensorBoard, resume."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from curiosity_replay.experiments import runner as experiment
from curiosity_replay.experiments.livelog import CSV_NAME, LiveLog, read_live_csv, tensorboard_available
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment, RunSpec, run_experiment

SPEC = RunSpec("pendulum", "prolonged", "hrbts", 0, "smoke")


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    """One uninterrupted smoke run, streamed to CSV and (when installed) TensorBoard."""
    root = tmp_path_factory.mktemp("live")
    tb = root / "tb" if tensorboard_available() else None
    stored = run_experiment(SPEC.env, SPEC.setting, SPEC.buffer, SPEC.seed, SPEC.profile, results=root / "res",
                            progress=False, tensorboard=tb)
    return root, stored


@pytest.mark.slow
def test_csv_stream_of_a_smoke_run_matches_the_stored_tables(straight):
    _, stored = straight
    live = read_live_csv(stored.path / CSV_NAME)
    assert list(live.columns) == ["step", "tag", "value"]
    ev = stored.table("eval").groupby(["step", "eval_task"])["return"].mean()
    for task in range(3):
        rows = live[live.tag == f"eval/return/task{task}"]
        want = ev.xs(task, level="eval_task")
        assert rows.step.tolist() == want.index.tolist()
        np.testing.assert_allclose(rows.value.to_numpy(), want.to_numpy(), rtol=1e-12)
    sac = stored.table("sac")
    assert len(sac) >= 1
    for col in ("q1_loss", "alpha", "mean_q"):
        rows = live[live.tag == f"sac/{col}"]
        assert rows.step.tolist() == sac.step.tolist()
        np.testing.assert_allclose(rows.value.to_numpy(), sac[col].to_numpy(), rtol=1e-12)
    cur = stored.table("curiosity")
    rows = live[live.tag == "curiosity/mean"]
    assert rows.step.tolist()[-1] == len(cur)
    np.testing.assert_allclose(rows.value.iloc[0], cur.curiosity.iloc[:1000].mean(), rtol=1e-9)
    bounds = stored.table("boundaries")
    rows = live[live.tag == "detector/boundary"]
    assert rows.step.tolist() == bounds.env_time.tolist()
    comp = live[live.tag.str.startswith("composition/")]
    shares = comp.groupby("step").value.sum()
    np.testing.assert_allclose(shares.to_numpy(), 1.0)
    assert len(live[live.tag == "train/episode_return"]) == len(stored.table("episodes"))


@pytest.mark.slow
def test_tensorboard_event_file_holds_the_scalars(straight):
    if not tensorboard_available():
        pytest.fail("tensorboard is pinned in environment.lock but not importable: pip install --no-deps -r "
                    "environment.lock")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    root, stored = straight
    folder = root / "tb" / stored.run_id
    events = list(folder.glob("events.out.tfevents.*"))
    assert events, f"no event file in {folder}"
    acc = EventAccumulator(str(folder))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert {"eval/return/task0", "eval/return/task2", "sac/alpha", "curiosity/mean", "composition/task0"} <= tags
    live = read_live_csv(stored.path / CSV_NAME)
    want = live[live.tag == "eval/return/task1"]
    got = acc.Scalars("eval/return/task1")
    assert [e.step for e in got] == want.step.tolist()
    np.testing.assert_allclose([e.value for e in got], want.value.to_numpy(), rtol=1e-6)  # float32 events


@pytest.mark.slow
def test_resumed_run_continues_the_csv_without_duplicates(straight, tmp_path, monkeypatch):
    _, stored = straight
    store = ResultsStore(tmp_path)
    original = Experiment.step
    state = {"checkpoint_t": None}

    def save_then_note(self):
        Experiment._save(self)
        state["checkpoint_t"] = self.t

    def step_until_killed(self):
        # Killed 150 steps after the first checkpoint: rows logged since then must not survive the resume.
        if state["checkpoint_t"] is not None and self.t >= state["checkpoint_t"] + 150:
            raise KeyboardInterrupt
        return original(self)

    monkeypatch.setattr(Experiment, "_save", Experiment.save_checkpoint, raising=False)
    monkeypatch.setattr(Experiment, "save_checkpoint", save_then_note)
    monkeypatch.setattr(Experiment, "step", step_until_killed)
    with pytest.raises(KeyboardInterrupt):
        Experiment(SPEC, store).run(checkpoint_every=400, progress=False)
    partial = read_live_csv(store.run_dir(SPEC.run_id()) / CSV_NAME)
    assert partial.step.max() > state["checkpoint_t"], "the killed run streamed past its checkpoint"
    monkeypatch.setattr(Experiment, "step", original)
    resumed = Experiment(SPEC, store).run(checkpoint_every=400, progress=False)
    got, want = read_live_csv(resumed.path / CSV_NAME), read_live_csv(stored.path / CSV_NAME)
    assert len(got) == len(want) and not got.duplicated().any()
    key = ["step", "tag", "value"]
    pd.testing.assert_frame_equal(got.sort_values(key, kind="stable").reset_index(drop=True),
                                  want.sort_values(key, kind="stable").reset_index(drop=True), check_exact=True)
    assert got.step.is_monotonic_increasing == want.step.is_monotonic_increasing


def test_live_log_rows_from_logs(tmp_path):
    logs = experiment.RunLogs()
    logs.eval += [(0, 0, 1.0, 0, -10.0, False), (0, 0, 1.0, 1, -20.0, False), (0, 1, 1.4, 0, -5.0, True)]
    logs.composition += [(0, "fifo", True, 0, 5, 0.0, 0.1), (0, "sub0", False, 0, 3, 0.0, 0.1),
                         (0, "sub1", False, 1, 1, 0.0, 0.1)]
    logs.curiosity += [np.array([float(i)]) for i in range(5)]
    log = LiveLog(tmp_path / "x" / CSV_NAME, curiosity_every=2, with_success=True)
    log.open(logs, None, 0, resumed=False)
    logs.sac.append((7, 1.0, 2.0, 3.0, 4.0, 0.5, 6.0))
    log.sync(logs, None)
    log.close(logs, None)
    frame = pd.read_csv(tmp_path / "x" / CSV_NAME)
    rows = {(int(s), t): v for s, t, v in frame.itertuples(index=False)}
    assert rows[(0, "eval/return/task0")] == -15.0 and rows[(0, "eval/success/task1")] == 1.0
    assert rows[(0, "composition/task0")] == 0.75 and rows[(0, "composition/task1")] == 0.25
    assert [rows[(s, "curiosity/mean")] for s in (2, 4, 5)] == [0.5, 2.5, 4.0]
    assert rows[(7, "sac/alpha")] == 0.5
    assert log.latest_returns == {0: -15.0, 1: -5.0}
    assert len(frame) == len(rows), "no row twice"


def test_tensorboard_dir_without_the_package_is_a_clear_error(tmp_path, monkeypatch):
    import curiosity_replay.experiments.livelog as livelog

    monkeypatch.setattr(livelog, "tensorboard_available", lambda: False)
    with pytest.raises(ValueError, match="needs the 'tensorboard' package"):
        LiveLog(tmp_path / CSV_NAME, tmp_path / "tb")


def test_run_id_does_not_depend_on_tensorboard(tmp_path):
    from curiosity_replay.experiments.sweep import make_jobs

    [a] = make_jobs("pendulum", "prolonged", ["hrbts"], [0], "smoke", tmp_path)
    [b] = make_jobs("pendulum", "prolonged", ["hrbts"], [0], "smoke", tmp_path, tensorboard=tmp_path / "tb")
    assert a.spec().run_id() == b.spec().run_id() and b.tensorboard == str((tmp_path / "tb").resolve())
