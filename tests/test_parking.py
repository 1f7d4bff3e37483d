"""Parked checkpoints (curiosity_paper.parking, `campaign --park`): an unfinished run kept in the repository
resumes in a results folder that never saw it, and ends equal to an uninterrupted run."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shutil
import types
from concurrent.futures import Future

import pandas as pd
import pytest
import torch

from curiosity_paper import campaign, campaign_pool, parking, shipping
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import Experiment
from curiosity_replay.experiments.sweep import run_job

SMOKE_ENTRY = """
[[entry]]
env = "pendulum"
setting = "prolonged"
profile = "smoke"
buffers = ["hrbts"]
seeds = 1
why = "a run of seconds"
"""


class _Killed(Exception):
    pass


@pytest.fixture(scope="module")
def killed(tmp_path_factory):
    """The smoke entry's run killed at two thirds of its length, after at least one checkpoint: (entries,
    the planned run, its results folder), trained once for the module."""
    root = tmp_path_factory.mktemp("killed")
    path = root / "campaign.toml"
    path.write_text(SMOKE_ENTRY)
    entries = campaign.load_campaign(path)
    results = (root / "results").resolve()
    [run] = campaign.plan(entries, results, root / "shipped", root / "parked")
    job = run.job
    kill_at = 2 * load_config(job.env, job.setting, job.profile).total_steps // 3
    original = Experiment.step

    def step(self):
        if self.t == kill_at:
            raise _Killed
        return original(self)

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as run_job trains, so that the resumed run can equal an uninterrupted one
    try:
        with pytest.MonkeyPatch.context() as patch, pytest.raises(_Killed):
            patch.setattr(Experiment, "step", step)
            Experiment(job.spec(), ResultsStore(results)).run(checkpoint_every=job.checkpoint_every, progress=False)
    finally:
        torch.set_num_threads(threads)
    return entries, run, results


def interrupted_run(tmp_path, killed):
    """A copy of the killed run's results folder in ``tmp_path``: (entries, the planned run, the folder)."""
    entries, run, source = killed
    results = (tmp_path / "results").resolve()
    shutil.copytree(source, results)
    return entries, dataclasses.replace(run, job=dataclasses.replace(run.job, results=str(results))), results


@pytest.mark.slow
def test_a_parked_run_resumes_on_a_bare_folder_and_equals_an_uninterrupted_run(tmp_path, killed):
    entries, run, results = interrupted_run(tmp_path, killed)
    shipped, parked = tmp_path / "shipped", tmp_path / "parked"
    [line] = campaign.park(campaign.plan(entries, results, shipped, parked), results, parked)
    at = parking.find(run.run_id, parked)
    assert at is not None and 0 < at.step and f"parked at step {at.step:,}" in line
    assert json.loads((parked / f"{run.run_id}.json").read_text())["sha256"] == at.sha256

    shutil.rmtree(results)  # the machine is gone; only the repository's parked copy is left
    assert parking.parked_ids(parked) == [run.run_id]
    [planned] = campaign.plan(entries, results, shipped, parked)
    assert (planned.state, planned.step) == ("parked", at.step) and planned.state in campaign.TO_TRAIN
    assert f"parked at step {at.step:,}" in campaign.format_plan(entries, [planned], {}, results, 1)
    [summary] = campaign.train(entries, results, workers=1, shipped=shipped, parked=parked)
    resumed = ResultsStore(results).load(run.run_id)
    assert resumed.meta["provenance"]["segments"][0]["to_step"] == at.step  # it did resume, not restart

    straight = ResultsStore(tmp_path / "straight")
    run_job(dataclasses.replace(run.job, results=str(straight.root)))
    reference = straight.load(run.run_id)
    assert sorted(reference.tables) == sorted(resumed.tables)
    for name in reference.tables:
        pd.testing.assert_frame_equal(reference.table(name), resumed.table(name), check_exact=True)

    _commit_every_segment(results / run.run_id)
    [shipped_line] = shipping.ship([summary["run_id"]], results, shipped, parked)
    assert "parked checkpoint removed" in shipped_line and parking.find(run.run_id, parked) is None
    assert not any(parked.iterdir()) and parking.parked_ids(parked) == []


def _commit_every_segment(run_dir):
    """Name a commit in every segment of a run's run.json (this test's tree may be uncommitted)."""
    sidecar = run_dir / "run.json"
    meta = json.loads(sidecar.read_text())
    meta["provenance"]["git_commit"] = "0" * 40
    for segment in meta["provenance"]["segments"]:
        segment["git_commit"] = "0" * 40
    sidecar.write_text(json.dumps(meta))


def test_a_tampered_parked_checkpoint_is_refused_and_nothing_is_copied(tmp_path, killed):
    entries, run, results = interrupted_run(tmp_path, killed)
    parked = tmp_path / "parked"
    parking.park(run.run_id, ResultsStore(results), parked)
    shutil.rmtree(results)
    pt = parked / f"{run.run_id}.pt"
    pt.write_bytes(pt.read_bytes()[:-4] + b"\0\0\0\0")
    with pytest.raises(ValueError, match="does not match the size and sha256"):
        parking.unpark(run.run_id, ResultsStore(results), parked)
    assert not ResultsStore(results).checkpoint_file(run.run_id).exists()


def test_the_results_folders_own_checkpoint_wins_over_a_parked_one(tmp_path, killed):
    entries, run, results = interrupted_run(tmp_path, killed)
    store, parked = ResultsStore(results), tmp_path / "parked"
    parking.park(run.run_id, store, parked)
    own = store.checkpoint_file(run.run_id).read_bytes()
    assert parking.unpark(run.run_id, store, parked) is None
    assert store.checkpoint_file(run.run_id).read_bytes() == own
    [planned] = campaign.plan(entries, results, tmp_path / "shipped", parked)
    assert planned.state == "interrupted"


def _checkpoint_at(store: ResultsStore, rid: str, step: int) -> None:
    """A checkpoint of run ``rid`` at env step ``step`` in ``store``, holding what parking reads (run id, step)."""
    path = store.checkpoint_file(rid)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(parking.ckpt.dumps({"run_id": rid, "t": step}))


def test_the_further_checkpoint_wins_and_parking_never_goes_back(tmp_path, capsys):
    """Machine B parked the run at step 1 000; machine A's results folder still holds its own at step 200."""
    path = tmp_path / "campaign.toml"
    path.write_text(SMOKE_ENTRY)
    entries = campaign.load_campaign(path)
    results, parked, shipped = (tmp_path / "a").resolve(), tmp_path / "parked", tmp_path / "shipped"
    rid = campaign.plan(entries, results, shipped, parked)[0].run_id
    _checkpoint_at(ResultsStore(tmp_path / "b"), rid, 1000)
    parking.park(rid, ResultsStore(tmp_path / "b"), parked)
    store = ResultsStore(results)
    _checkpoint_at(store, rid, 200)
    files = {p.name: p.read_bytes() for p in parked.iterdir()}

    [run] = campaign.plan(entries, results, shipped, parked)
    assert (run.state, run.step) == ("parked", 1000)
    assert ("parked at step 1,000 (this folder's checkpoint is at step 200; it resumes from the parked one)"
            in campaign.format_plan(entries, [run], {}, results, 1))
    # --park, the parking after --stop-after, and a plan made before machine B parked all keep the parked one.
    [line] = campaign.park([run], results, parked)
    assert "not parked again: kept the parked checkpoint at step 1,000" in line
    [line] = campaign.park([dataclasses.replace(run, state="interrupted", step=200)], results, parked)
    assert f"not parked: run {rid} is parked at step 1,000 in {parked}, further than the checkpoint at step 200" in line
    campaign._park_stopped(argparse.Namespace(file=str(path)), [{"run_id": rid, "stopped": True}], results, parked)
    assert "not parked again" in capsys.readouterr().out
    with pytest.raises(parking.BehindParkedError, match=f"delete {rid}.pt and {rid}.json there first"):
        parking.park(rid, store, parked)
    assert {p.name: p.read_bytes() for p in parked.iterdir()} == files  # nothing replaced, nothing left over

    # Training copies the further one over this folder's, saying so; then both are at step 1 000, and this
    # folder's is used without a note.
    pool = types.SimpleNamespace(submit=lambda *args: Future())
    campaign_pool.LocalRuns(1, None, None).start(pool, run, results, parked, False)
    assert (f"({rid}, parked; this folder's checkpoint is at step 200; it resumes from the parked one)"
            in capsys.readouterr().out)
    assert parking.checkpoint_step(store.checkpoint_file(rid)) == 1000
    [run] = campaign.plan(entries, results, shipped, parked)
    assert (run.state, run.step, run.note) == ("interrupted", 1000, "")  # the same checkpoint twice: no note
    _checkpoint_at(store, rid, 1500)  # training goes on here past the parked one, which the note then names
    [run] = campaign.plan(entries, results, shipped, parked)
    assert (run.state, run.step, run.note) == ("interrupted", 1500, "the parked checkpoint is at step 1,000; it "
                                                                     "resumes from this folder's")


def test_a_parked_checkpoint_wins_over_a_run_folder_without_one(tmp_path):
    """A run folder with a heartbeat but no checkpoint would start over: the parked checkpoint resumes it."""
    path = tmp_path / "campaign.toml"
    path.write_text(SMOKE_ENTRY)
    entries = campaign.load_campaign(path)
    results, parked = (tmp_path / "a").resolve(), tmp_path / "parked"
    rid = campaign.plan(entries, results, tmp_path / "shipped", parked)[0].run_id
    _checkpoint_at(ResultsStore(tmp_path / "b"), rid, 400)
    parking.park(rid, ResultsStore(tmp_path / "b"), parked)
    (results / rid).mkdir(parents=True)
    (results / rid / "progress.json").write_text(json.dumps({"step": 1100, "total_steps": 1200}))
    [run] = campaign.plan(entries, results, tmp_path / "shipped", parked)
    assert (run.state, run.step, run.note) == ("parked", 400, "this folder has no checkpoint; it resumes from the "
                                                             "parked one")
    assert parking.unpark(rid, ResultsStore(results), parked) is not None
    assert parking.checkpoint_step(ResultsStore(results).checkpoint_file(rid)) == 400


def test_parking_needs_a_checkpoint_of_that_run(tmp_path, killed):
    entries, run, results = interrupted_run(tmp_path, killed)
    store, parked = ResultsStore(results), tmp_path / "parked"
    with pytest.raises(FileNotFoundError, match="holds no checkpoint of run 0000"):
        parking.park("0000000000000000", store, parked)
    other = store.checkpoint_file("0000000000000000")
    other.parent.mkdir(parents=True)
    shutil.copyfile(store.checkpoint_file(run.run_id), other)
    with pytest.raises(parking.ckpt.CheckpointError, match="belongs to run"):
        parking.park("0000000000000000", store, parked)
    assert not list(parked.iterdir())  # nothing half-parked


def test_a_bad_sidecar_says_which_file_and_what_to_do(tmp_path):
    parked = tmp_path / "parked"
    parked.mkdir()
    (parked / "abcd.json").write_text("{\"run_id\": \"abcd\"}")
    with pytest.raises(ValueError, match=r"abcd.json is not a parked run's sidecar .* Delete it"):
        parking.find("abcd", parked)
    (parked / "abcd.json").write_text(json.dumps({k: 1 for k in parking.SIDECAR_KEYS} | {"run_id": "abcd"}))
    with pytest.raises(ValueError, match="abcd.pt is missing"):
        parking.find("abcd", parked)
    assert parking.find("other", parked) is None


def test_park_cli_with_nothing_unfinished(tmp_path, capsys):
    path = tmp_path / "campaign.toml"
    path.write_text(SMOKE_ENTRY)
    (tmp_path / "results").mkdir()
    assert campaign.main(["--file", str(path), "--results", str(tmp_path / "results"), "--park"]) == 0
    assert "no unfinished run with a checkpoint to park" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        campaign.main(["--file", str(path), "--results", str(tmp_path / "results"), "--park", "0123456789abcdef"])
    assert "0123456789abcdef is no run of the campaign" in capsys.readouterr().err


def test_dry_run_names_a_parked_run_that_no_entry_lists(tmp_path, capsys, monkeypatch):
    """A parked run whose id no entry gives (the code's RESULTS_VERSION moved on, or its entry went) is named."""
    path = tmp_path / "campaign.toml"
    path.write_text(SMOKE_ENTRY)
    parked = tmp_path / "parked"
    parked.mkdir()
    (parked / "feedfacefeedface.json").write_text("{}")
    monkeypatch.setattr(parking, "parked_dir", lambda: parked)
    assert campaign.main(["--file", str(path), "--results", str(tmp_path / "results"), "--dry-run", "--no-probe"]) == 0
    assert "parked but in no entry: feedfacefeedface" in capsys.readouterr().out
