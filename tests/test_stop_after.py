"""A time limit that ends in a checkpoint (``stop_at``, ``run --stop-after``, ``campaign --stop-after``): a run
stopped at its deadline resumes where it stopped and ends bit-identical to an uninterrupted run; the campaign
starts nothing after the limit and parks what it stopped."""

from __future__ import annotations

import time
import types

import pandas as pd
import pytest
import torch

from curiosity_paper import campaign, parking
from curiosity_replay.experiments import cli, runner
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment, RunSpec, RunStopped, check_stop_at
from curiosity_replay.experiments.status import run_status

SPEC = RunSpec("pendulum", "prolonged", "hrbts", 1, "smoke")  # T = 1 200 steps, episodes of 200

TWO_RUNS = """
[[entry]]
env = "pendulum"
setting = "prolonged"
profile = "smoke"
buffers = ["fifo"]
seeds = "0,1"
why = "two runs of seconds"
"""


@pytest.fixture
def one_thread():
    """One torch thread, as the command line and the campaign train, restored afterwards."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _clock_passes_deadline_at(experiment: Experiment, step: int) -> types.SimpleNamespace:
    """A stand-in for the runner's ``time`` module whose wall clock reaches 1e12 once ``experiment`` has trained
    ``step`` steps (before: 0); its ``perf_counter`` is the real one."""
    return types.SimpleNamespace(perf_counter=time.perf_counter,
                                 time=lambda: 1e12 if experiment.t >= step else 0.0)


@pytest.mark.slow
def test_a_run_stopped_at_its_deadline_resumes_there_and_equals_an_uninterrupted_run(tmp_path, one_thread,
                                                                                    monkeypatch):
    straight = Experiment(SPEC, ResultsStore(tmp_path / "straight")).run(progress=False)

    store = ResultsStore(tmp_path / "stopped")
    experiment = Experiment(SPEC, store)
    with monkeypatch.context() as patch:
        # The deadline passes at step 750, inside the fourth episode: the run ends that episode (800) and stops.
        patch.setattr(runner, "time", _clock_passes_deadline_at(experiment, 750))
        with pytest.raises(RunStopped, match=r"stopped at its deadline at step 800 of 1,200") as stop:
            experiment.run(progress=False, stop_at=1e9)  # no checkpoint_every: the stop writes its own
    assert (stop.value.run_id, stop.value.step, stop.value.total_steps) == (SPEC.run_id(), 800, 1200)
    assert store.checkpoint_file(SPEC.run_id()).is_file() and not store.is_complete(SPEC.run_id())
    status = run_status(store, SPEC.run_id())
    assert (status.state, status.step) == ("interrupted", 800)

    resumed = Experiment(SPEC, store).run(progress=False)
    assert resumed.meta["provenance"]["segments"][0]["to_step"] == 800  # it resumed, not restarted
    assert not store.checkpoint_file(SPEC.run_id()).exists()
    assert sorted(resumed.tables) == sorted(straight.tables)
    for name in straight.tables:
        pd.testing.assert_frame_equal(straight.table(name), resumed.table(name), check_exact=True)


@pytest.mark.parametrize("value", [True, float("nan"), float("inf"), "soon", [1.0]])
def test_a_deadline_that_is_not_a_finite_time_is_refused_before_any_work(tmp_path, value):
    assert check_stop_at(None) is None and check_stop_at(5) == 5.0
    with pytest.raises(ValueError, match="stop_at must be a wall-clock time in seconds since the epoch"):
        Experiment(SPEC, ResultsStore(tmp_path / "r")).run(progress=False, stop_at=value)
    assert not (tmp_path / "r").exists()
    entries = campaign.load_campaign(_write(tmp_path, TWO_RUNS))
    with pytest.raises(ValueError, match="stop_at must be"):
        campaign.train(entries, tmp_path / "c", workers=1, stop_at=value)
    assert not (tmp_path / "c").exists()


@pytest.mark.slow
def test_run_stop_after_says_where_it_stopped_and_the_same_command_finishes_it(tmp_path, capsys, one_thread):
    argv = ["run", "--env", "pendulum", "--setting", "prolonged", "--buffer", "fifo", "--seed", "0",
            "--profile", "smoke", "--results", str(tmp_path)]
    assert cli.main([*argv, "--stop-after", "1e-9"]) == 0  # already passed: it stops at its first episode end
    rid = RunSpec("pendulum", "prolonged", "fifo", 0, "smoke").run_id()
    assert f"run {rid} stopped at its deadline at step 200 of 1,200, with a checkpoint" in capsys.readouterr().out
    assert cli.main(argv) == 0
    assert ResultsStore(tmp_path).is_complete(rid)
    assert ResultsStore(tmp_path).load(rid).meta["provenance"]["segments"][0]["to_step"] == 200


@pytest.mark.parametrize("value", ["0", "-1", "nan", "inf"])
def test_run_refuses_a_stop_after_that_is_not_a_positive_number_of_hours(tmp_path, capsys, value):
    with pytest.raises(SystemExit) as err:
        cli.main(["run", "--env", "pendulum", "--setting", "prolonged", "--buffer", "fifo", "--seed", "0",
                  "--profile", "smoke", "--results", str(tmp_path / "r"), "--stop-after", value])
    assert err.value.code == 2 and "--stop-after must be a positive number of hours" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_campaign_stop_after_stops_the_run_parks_it_and_starts_no_other(tmp_path, capsys):
    path, results, parked = _write(tmp_path, TWO_RUNS), (tmp_path / "results").resolve(), tmp_path / "parked"
    # A limit of about 2 s: the first run starts, stops at the first episode end after it; the second never starts.
    assert campaign.main(["--file", str(path), "--results", str(results), "--parked", str(parked),
                          "--workers", "1", "--stop-after", "0.0005"]) == 0
    out = capsys.readouterr().out
    first, second = campaign.plan(campaign.load_campaign(path), results, tmp_path / "shipped", parked)
    assert f"stopped at its time limit at step {first.step:,} of 1,200, with a checkpoint ({first.run_id})" in out
    assert "0 runs trained" in out and f"parked in {parked}" in out
    at = parking.find(first.run_id, parked)
    assert at is not None and at.step == first.step and f"parked at step {at.step:,}" in out
    assert first.state == "interrupted" and second.state == "missing"


@pytest.mark.parametrize("args, message", [
    (["--stop-after", "0"], "--stop-after must be a positive number of hours"),
    (["--stop-after", "2", "--hours", "2"], "give one"),
    (["--stop-after", "2", "--ship"], "--stop-after is a limit for training"),
    (["--stop-after", "2", "--dry-run"], "--stop-after is a limit for training"),
    (["--stop-after", "2", "--executor", "ray"], "a Ray cluster's scheduler"),
])
def test_the_campaign_cli_refuses_a_bad_time_limit(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as err:
        campaign.main(["--file", str(_write(tmp_path, TWO_RUNS)), "--results", str(tmp_path / "r"), *args])
    assert err.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def _write(tmp_path, text: str):
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_a_sweep_bar_says_where_a_stopped_job_stopped(capsys):
    """A job given ``stop_at`` comes back without a stored run's wall time: the sweep's bar names its step."""
    from tqdm import tqdm

    from curiosity_replay.experiments.sweep import TrainingNote

    bar = tqdm(total=1, file=None, disable=False)
    note = TrainingNote(bar, [])
    note.finished({"run_id": "x", "label": "pendulum/prolonged/fifo/seed0/smoke", "stopped": True, "step": 200,
                   "total_steps": 1200, "wall_s": 1.0})
    note.close()
    bar.close()
    assert "pendulum/prolonged/fifo/seed0/smoke: stopped at step 200, with a checkpoint" in capsys.readouterr().err
