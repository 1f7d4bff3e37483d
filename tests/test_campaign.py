"""The campaign (paper/campaign.toml, `python -m curiosity_paper campaign`): its file, plan, training and shipping."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from curiosity_paper import campaign, planning, shipping
from curiosity_replay.experiments.cli import parse_set
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import CorruptResultsError, ResultsStore
from curiosity_replay.experiments.sweep import job_run_id

SMOKE_ENTRY = """
[[entry]]
env = "pendulum"
setting = "prolonged"
profile = "smoke"
buffers = ["fifo"]
seeds = 0
why = "a run of seconds"
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def test_the_shipped_campaign_resolves_and_keeps_the_projects_order():
    entries = campaign.load_campaign()
    keys = [(e.env, e.setting, e.profile) for e in entries]
    # Sizing comes before any grid of its environment, and seed 0 of the prolonged grids of the other
    # environments (Hopper and Meta-World, which end within a session, before Walker2d) comes before the
    # paper-profile Pendulum frequent runs.
    first_grid = {env: min(i for i, k in enumerate(keys) if k[0] == env and k[1] != "prolonged_first")
                  for env in ("hopper", "walker2d", "metaworld")}
    for env, at in first_grid.items():
        assert keys.index((env, "prolonged_first", "quick")) < at
    order = ("hopper", "metaworld", "walker2d")
    prolonged = [keys.index((env, "prolonged", "quick")) for env in order]
    assert prolonged == sorted(prolonged) == [first_grid[env] for env in order]
    assert max(prolonged) < keys.index(("pendulum", "frequent", "paper"))
    assert entries[keys.index(("pendulum", "frequent", "paper"))].buffers == ("hcb", "hrbts")
    assert all(e.why for e in entries)


def test_an_entrys_title_gives_overrides_that_set_reads_back_to_the_same_runs(tmp_path):
    """The dry run's title of each entry with overrides, copied onto a command line, trains the same runs
    (before: ``--set detector.task_similarity=True``, which ``--set`` reads as the string "True")."""
    with_set = [e for e in campaign.load_campaign() if e.overrides]
    assert with_set
    nested = tmp_path / "nested.toml"  # a table in `set` becomes dotted keys
    nested.write_text('[[entry]]\nenv = "pendulum"\nsetting = "prolonged"\nprofile = "smoke"\nbuffers = "hrbts"\n'
                      'seeds = 0\nset = { detector = { k = 300 } }\nwhy = "nested"\n')
    [entry] = campaign.load_campaign(nested)
    assert entry.title().endswith(" --set detector.k=300")
    with_set.append(entry)
    for entry in with_set:
        flags = entry.title().split(" --set ")[1:]
        parsed = parse_set(flags) or {}
        again = campaign.Entry(entry.env, entry.setting, entry.profile, entry.buffers, entry.seeds,
                               tuple(sorted(parsed.items())))
        assert [job_run_id(j) for j in again.jobs(tmp_path)] == [job_run_id(j) for j in entry.jobs(tmp_path)]


def test_a_run_checkpoints_every_tenth_or_every_5000_steps_if_sooner(tmp_path):
    """A killed campaign loses at most 5 000 steps of a run: minutes, where a tenth of Walker2d is an hour."""
    entries = {(e.env, e.setting, e.profile): e for e in campaign.load_campaign()}
    pendulum, walker = entries["pendulum", "prolonged", "quick"], entries["walker2d", "prolonged", "quick"]
    assert {job.checkpoint_every for job in pendulum.jobs(tmp_path)} == {4_500}  # 45 000 steps
    assert {job.checkpoint_every for job in walker.jobs(tmp_path)} == {5_000}  # 400 000 steps


@pytest.mark.parametrize(("body", "message"), [
    (SMOKE_ENTRY.replace('why =', 'whyy ='), "unknown keys ['whyy']"),
    (SMOKE_ENTRY.replace('seeds = 0\n', ''), "missing keys ['seeds']"),
    (SMOKE_ENTRY.replace('["fifo"]', '["fifo", "lifo"]'), "unknown buffer"),
    (SMOKE_ENTRY.replace('"prolonged"', '"prolongued"'), "prolongued"),
    (SMOKE_ENTRY.replace('seeds = 0', 'seeds = "2-1"'), "runs backwards"),
    (SMOKE_ENTRY + 'set = { eval_episodes = 0 }\n', "eval_episodes"),
    (SMOKE_ENTRY.replace('seeds = 0', 'seeds = true'), "seeds is"),
    (SMOKE_ENTRY.replace('["fifo"]', '[1, 2]'), "a non-empty list of distinct names"),
    (SMOKE_ENTRY.replace('["fifo"]', '[]'), "got []"),
    (SMOKE_ENTRY.replace('["fifo"]', '["fifo", "fifo"]'), "distinct names"),
    (SMOKE_ENTRY.replace('why = "a run of seconds"', 'why = 5'), "why must be a string"),
    ("title = 'x'\n" + SMOKE_ENTRY, "nothing else"),
    ("[[entry]\n", "not valid TOML"),
])
def test_a_bad_campaign_file_fails_at_once_naming_the_entry(tmp_path, body, message):
    with pytest.raises(ValueError, match="entry 1|TOML|nothing else") as err:
        campaign.load_campaign(write(tmp_path, body))
    assert message in str(err.value)


def test_a_missing_campaign_file_says_which(tmp_path):
    with pytest.raises(FileNotFoundError, match="none.toml does not exist; pass --file"):
        campaign.load_campaign(tmp_path / "none.toml")
    with pytest.raises(FileNotFoundError, match="is a folder; pass --file"):
        campaign.load_campaign(tmp_path)


def test_a_run_listed_twice_is_planned_once_for_its_first_entry(tmp_path):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY + SMOKE_ENTRY.replace('["fifo"]', '"fifo,hrb"')))
    runs = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    assert [(r.entry, r.name, r.state) for r in runs] == [(1, "fifo/seed0", "missing"), (2, "hrb/seed0", "missing")]


def test_an_interrupted_run_is_planned_for_training(tmp_path):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY))
    [run] = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    checkpoint = ResultsStore(tmp_path / "results").checkpoint_file(run.run_id)
    checkpoint.parent.mkdir(parents=True)
    checkpoint.write_bytes(b"")
    [again] = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    assert again.state == "interrupted" and again.state in campaign.TO_TRAIN


def test_a_class_without_records_is_estimated_from_its_envs_other_class_and_the_curiosity_cost(tmp_path):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY.replace('["fifo"]', '"fifo,hrbts"')))
    fifo, hrbts = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    total = load_config("pendulum", "prolonged", "smoke").total_steps
    # Hopper's curiosity runs ran at half the speed of its others; Pendulum has only runs without curiosity.
    speeds = {("hopper", "quick", False): 40.0, ("hopper", "quick", True): 20.0, ("pendulum", "smoke", False): 10.0}
    assert campaign.curiosity_cost(speeds) == 0.5
    left = campaign.seconds_left([fifo, hrbts], speeds, probe=False)
    assert left[fifo.run_id] == (total / 10.0, "recorded runs")
    assert left[hrbts.run_id][0] == pytest.approx(total / 5.0)
    assert "x 0.50" in left[hrbts.run_id][1]
    # Without a pair of classes on record there is no cost to scale by, and without a probe no estimate.
    assert campaign.curiosity_cost({("pendulum", "smoke", False): 10.0}) is None
    assert hrbts.run_id not in campaign.seconds_left([hrbts], {("pendulum", "smoke", False): 10.0}, probe=False)


def _record(root: Path, name: str, buffer: str, total: int, wall: float, overrides: dict) -> None:
    (root / name).mkdir(parents=True)
    meta = {"env": "walker2d", "profile": "quick", "buffer": buffer, "config": {"total_steps": total},
            "wall_time_s": wall, "overrides": overrides}
    (root / name / "run.json").write_text(json.dumps(meta))


def test_runs_with_overrides_set_a_speed_only_where_no_plain_run_of_their_class_is_on_record(tmp_path):
    sizing = {"buffer_scale": 1.0, "time_scale": 1.0}
    _record(tmp_path, "sizing1", "fifo", 250_000, 25_000.0, sizing)  # 10 steps/s
    _record(tmp_path, "sizing2", "fifo", 125_000, 12_500.0, sizing)
    _record(tmp_path, "hcb_sizing", "hcb", 100_000, 20_000.0, sizing)  # 5 steps/s
    store = ResultsStore(tmp_path)
    assert campaign.recorded_speeds([store]) == {("walker2d", "quick", False): 10.0, ("walker2d", "quick", True): 5.0}
    _record(tmp_path, "grid", "fifo", 500_000, 12_500.0, {})  # 40 steps/s: the sizing runs no longer count
    assert campaign.recorded_speeds([store]) == {("walker2d", "quick", False): 40.0, ("walker2d", "quick", True): 5.0}


def test_a_long_campaign_reads_its_file_again_before_each_run(tmp_path, capsys):
    """Entries are re-read before each run: an entry removed meanwhile is not trained (nothing here is),
    and a file that stops parsing keeps the entries read before, with a warning."""
    path = write(tmp_path, SMOKE_ENTRY)
    entries = campaign.load_campaign(path)
    assert campaign.train(entries, tmp_path / "results", workers=1, shipped=tmp_path / "shipped",
                          reload=lambda: []) == []
    assert not (tmp_path / "results").exists() or not any((tmp_path / "results").glob("*/run.json"))
    path.write_text("[[entry]]\nenv = 3\n")
    kept = campaign._reread(lambda: campaign.load_campaign(path), entries)
    assert kept == entries and "not re-read" in capsys.readouterr().out
    path.write_text(SMOKE_ENTRY + SMOKE_ENTRY.replace('["fifo"]', '["hrb"]'))
    assert len(campaign._reread(lambda: campaign.load_campaign(path), entries)) == 2


@pytest.mark.slow
def test_train_dry_run_and_ship_a_real_run(tmp_path, capsys):
    """A smoke run trained by the campaign, listed as finished, shipped (checked, moved), then listed as shipped."""
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY))
    results, shipped = (tmp_path / "results").resolve(), tmp_path / "shipped"
    [summary] = campaign.train(entries, results, workers=1, shipped=shipped)
    rid = summary["run_id"]
    assert "done in" in capsys.readouterr().out
    [run] = campaign.plan(entries, results, shipped)
    assert (run.run_id, run.state) == (rid, "finished")
    text = campaign.format_plan(entries, [run], {}, results, 2, " --file c.toml")
    assert f"fifo/seed0     {rid}  finished" in text and "--file c.toml --ship" in text
    assert run.wall_s == summary["run_wall_s"] and f"{run.wall_s:,.0f} s wall" in text  # its run.json's wall time
    assert campaign.train(entries, results, workers=1, shipped=shipped) == []  # nothing left to train

    # A run trained from uncommitted code is refused; one trained from a commit ships (this test's tree may
    # be either, so the sidecar names each in turn).
    sidecar = results / rid / "run.json"
    meta = json.loads(sidecar.read_text())
    meta["provenance"]["git_commit"] = "0" * 40 + "+dirty"
    sidecar.write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="not a commit"):
        shipping.ship([rid], results, shipped)
    meta["provenance"]["git_commit"] = "0" * 40
    for segment in meta["provenance"].get("segments") or []:
        segment["git_commit"] = "0" * 40
    sidecar.write_text(json.dumps(meta))

    # A table that does not match its recorded hash is refused, and nothing is shipped.
    backup = tmp_path / "backup"
    shutil.copytree(results / rid, backup)
    eval_table = results / rid / "eval.parquet"
    eval_table.write_bytes(eval_table.read_bytes()[:-8] + b"\0" * 8)
    with pytest.raises(CorruptResultsError):
        shipping.ship([rid], results, shipped)
    assert not (shipped / rid).exists()
    shutil.rmtree(results / rid)
    shutil.copytree(backup, results / rid)

    said: list[str] = []
    [line] = shipping.ship([rid, rid], results, shipped, say=said.append)  # listed twice, shipped once
    assert said == [line] and "shipped to" in line and not (results / rid).exists()
    stored = ResultsStore(shipped).load(rid)
    assert stored.meta["run_id"] == rid and not (shipped / rid / "live.csv").exists()
    assert all(stored.table(name) is not None for name in stored.tables)
    [run] = campaign.plan(entries, results, shipped)
    assert run.state == "shipped"

    # A campaign of another clone on the same results folder (its own paper/results/ lacks the run) counts it
    # as shipped from the note ship left, and trains nothing; without the shipped copy the note counts for nothing.
    other_clone = tmp_path / "other_clone_results"
    [run] = campaign.plan(entries, results, other_clone)
    assert (run.state, run.wall_s, run.shipped_to) == ("shipped", summary["run_wall_s"], shipped.resolve())
    assert f"into {shipped.resolve()}" in campaign.format_plan(entries, [run], {}, results, 2)
    assert campaign.train(entries, results, workers=1, shipped=other_clone) == []
    shutil.rmtree(shipped / rid)
    [run] = campaign.plan(entries, results, other_clone)
    assert run.state == "missing"


def test_ship_refuses_a_run_whose_configuration_hashes_elsewhere(tmp_path):
    """The run id is recomputed from run.json: a sidecar edited by hand cannot ship under the old id."""
    src = next(p for p in sorted(Path("paper/results").iterdir()) if (p / "run.json").is_file())
    results = tmp_path / "results"
    shutil.copytree(src, results / src.name)
    meta = json.loads((results / src.name / "run.json").read_text())
    meta["seed"] = int(meta["seed"]) + 100
    (results / src.name / "run.json").write_text(json.dumps(meta))
    with pytest.raises(CorruptResultsError, match="hashes to another run id"):
        shipping.ship([src.name], results, tmp_path / "shipped")
    assert not (tmp_path / "shipped" / src.name).exists()


@pytest.mark.parametrize("modes", [["--dry-run", "--ship"], ["--dry-run", "--park"], ["--ship", "--park"]])
def test_the_cli_takes_one_mode_at_a_time(tmp_path, capsys, modes):
    """A --dry-run beside --ship shipped; --park beside --ship was dropped."""
    with pytest.raises(SystemExit) as exit_:
        campaign.main(["--file", str(write(tmp_path, SMOKE_ENTRY)), "--results", str(tmp_path / "r"), *modes])
    assert exit_.value.code == 2 and "not allowed with argument" in capsys.readouterr().err


def test_the_cli_refuses_a_parked_file_and_ship_ids_of_no_entry(tmp_path, capsys):
    path, results, afile = write(tmp_path, SMOKE_ENTRY), str(tmp_path / "r"), tmp_path / "afile"
    afile.write_text("")
    with pytest.raises(SystemExit):
        campaign.main(["--file", str(path), "--results", results, "--parked", str(afile), "--dry-run"])
    assert f"--parked {afile} is a file; pass a folder" in capsys.readouterr().err
    (tmp_path / "existing").mkdir()
    with pytest.raises(SystemExit):
        campaign.main(["--file", str(path), "--results", str(tmp_path / "existing"), "--ship", "0123456789abcdef"])
    assert "--ship: 0123456789abcdef is no run of the campaign" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("mode", [["--dry-run", "--no-probe"], ["--ship"], ["--park"]])
def test_the_cli_refuses_a_results_file_and_ship_or_park_a_missing_folder(tmp_path, capsys, mode):
    """A file given for --results is refused by every mode, as by training; --ship and --park read the folder,
    so a missing one is refused too (a dry run lists every run of a missing folder as missing)."""
    path, afile, missing = write(tmp_path, SMOKE_ENTRY), tmp_path / "afile", tmp_path / "none"
    afile.write_text("x")
    with pytest.raises(SystemExit) as err:
        campaign.main(["--file", str(path), "--results", str(afile), *mode])
    assert err.value.code == 2 and f"results folder {afile} exists but is not a directory" in capsys.readouterr().err
    argv = ["--file", str(path), "--results", str(missing), *mode]
    if mode[0] == "--dry-run":
        assert campaign.main(argv) == 0 and "1 missing" in capsys.readouterr().out
    else:
        with pytest.raises(SystemExit) as err:
            campaign.main(argv)
        assert err.value.code == 2 and f"results folder {missing} does not exist" in capsys.readouterr().err
    assert not missing.exists()


def test_the_cli_refuses_an_address_without_the_ray_executor(tmp_path, capsys):
    with pytest.raises(SystemExit):
        campaign.main(["--file", str(write(tmp_path, SMOKE_ENTRY)), "--results", str(tmp_path / "r"),
                       "--address", "auto"])
    assert "names a Ray cluster, but the executor is 'local'" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_dry_run_cli_lists_states_and_hours(tmp_path, capsys):
    path = write(tmp_path, SMOKE_ENTRY)
    assert campaign.main(["--file", str(path), "--results", str(tmp_path / "r"), "--dry-run", "--no-probe"]) == 0
    out = capsys.readouterr().out
    assert "1. pendulum/prolonged/smoke fifo seeds 0: a run of seconds" in out
    assert "fifo/seed0" in out and "missing" in out and "CPU hours left" in out


def test_cli_refuses_bad_numbers(tmp_path):
    with pytest.raises(SystemExit) as err:
        campaign.main(["--workers", "0", "--dry-run"])
    assert err.value.code == 2


# ------------------------------------------------------------------------------------------ budget
def test_a_budget_starts_a_run_only_where_its_estimate_fits_and_says_once_why_not(tmp_path, capsys):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY))
    [run] = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    now = [0.0]
    budget = campaign.Budget(1 / 36, lambda r: (100.0, "a test"), clock=lambda: now[0])  # 100 s
    assert budget.fits(run) and capsys.readouterr().out == ""
    now[0] = 1.0  # 99 s remain
    assert not budget.fits(run) and not budget.fits(run)
    [line] = capsys.readouterr().out.splitlines()
    assert "pendulum/prolonged/fifo/seed0/smoke" in line and "not started: ~0.0 h left (a test)" in line
    # A run without an estimate never fits.
    assert not campaign.Budget(100, lambda r: None).fits(run)
    assert "no estimate" in capsys.readouterr().out
    # Nothing is trained when no run fits.
    assert campaign.train(entries, tmp_path / "results", workers=1, shipped=tmp_path / "shipped",
                          budget=budget) == []
    assert not any((tmp_path / "results").glob("*/run.json"))


def test_an_interrupted_run_is_estimated_by_its_own_last_speed(tmp_path):
    [run] = campaign.plan(campaign.load_campaign(write(tmp_path, SMOKE_ENTRY)), tmp_path / "results",
                          tmp_path / "shipped")
    total = load_config("pendulum", "prolonged", "smoke").total_steps
    halfway = campaign.PlannedRun(run.entry, run.job, run.run_id, "interrupted", total // 2, total, 5.0)
    left = campaign.seconds_left([halfway], {("pendulum", "smoke", False): 1000.0}, probe=False)
    assert left == {run.run_id: ((total - total // 2) / 5.0, "its heartbeat")}


def test_a_run_without_a_checkpoint_is_costed_from_step_0(tmp_path):
    """A heartbeat at step 1 100 with no checkpoint (a sweep without --checkpoint-every) means a restart."""
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY))
    results = tmp_path / "results"
    rid = campaign.plan(entries, results, tmp_path / "shipped")[0].run_id
    (results / rid).mkdir(parents=True)
    (results / rid / "progress.json").write_text(json.dumps({"step": 1100, "total_steps": 1200, "steps_per_s": 5.0}))
    [run] = campaign.plan(entries, results, tmp_path / "shipped")
    assert (run.state, run.step) == ("missing", None)
    left = campaign.seconds_left([run], {("pendulum", "smoke", False): 10.0}, probe=False)
    assert left == {rid: (1200 / 10.0, "recorded runs")}
    assert campaign.budget_starts([run], left, 1, 100 / 3600) == []  # the whole run does not fit 100 s


def test_the_dry_runs_hours_on_workers_are_never_below_the_longest_run_and_unknown_without_estimates(tmp_path):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY.replace('["fifo"]', '"fifo,hrb,mtr"')))
    results = tmp_path / "results"
    a, b, c = campaign.plan(entries, results, tmp_path / "shipped")
    hour = {r.run_id: (3600.0, "a test") for r in (a, b, c)}
    assert "about 1.0 CPU hours left, 1.0 h on 2 workers" in campaign.format_plan(entries, [a], hour, results, 2)
    assert "about 3.0 CPU hours left, 2.0 h on 2 workers" in campaign.format_plan(entries, [a, b, c], hour, results, 2)
    text = campaign.format_plan(entries, [a, b], {a.run_id: hour[a.run_id]}, results, 2)
    assert "about 1.0 CPU hours left, 1.0 h on 2 workers (1 runs without an estimate)" in text
    text = campaign.format_plan(entries, [a], {}, results, 2)
    assert "CPU hours left unknown (1 runs without an estimate)" in text and "0.0" not in text.splitlines()[-1]
    assert planning.wall_seconds([3.0, 1.0, 1.0, 1.0], 2) == 3.0 and planning.wall_seconds([], 2) == 0.0


@pytest.mark.parametrize("value", [True, 0, -1.0, float("nan"), float("inf"), "2"])
def test_a_budget_that_is_not_a_positive_number_of_hours_is_refused(value):
    with pytest.raises(ValueError, match="--hours must be a positive number"):
        campaign.Budget(value)


def test_budget_starts_gives_each_run_in_order_to_the_first_free_worker_where_it_fits(tmp_path):
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY.replace('["fifo"]', '"fifo,hrb,mtr,hcb"')))
    a, b, c, d = campaign.plan(entries, tmp_path / "results", tmp_path / "shipped")
    hours = {a.run_id: 1.0, b.run_id: 3.0, c.run_id: 1.0, d.run_id: 0.5}
    left = {rid: (3600.0 * h, "test") for rid, h in hours.items()}
    # b (3 h) never fits 2 h; c goes to the idle second worker, d after a on the first.
    assert campaign.budget_starts([a, b, c, d], left, 2, 2.0) == [a, c, d]
    assert campaign.budget_starts([a, b, c, d], left, 1, 2.0) == [a, c]
    shipped = campaign.PlannedRun(a.entry, a.job, a.run_id, "shipped")
    assert campaign.budget_starts([shipped, d], left, 1, 2.0) == [d]


@pytest.mark.parametrize("args, message", [
    (["--hours", "0"], "--hours must be a positive number"),
    (["--hours", "nan"], "--hours must be a positive number"),
    (["--hours", "2", "--ship"], "--ship and --park take none"),
    (["--hours", "2", "--executor", "ray"], "a Ray cluster's scheduler"),
    (["--hours", "2", "--dry-run", "--no-probe"], "drop --no-probe"),
])
def test_the_cli_refuses_a_bad_budget(tmp_path, capsys, args, message):
    with pytest.raises(SystemExit) as err:
        campaign.main(["--file", str(write(tmp_path, SMOKE_ENTRY)), "--results", str(tmp_path / "r"), *args])
    assert err.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.slow
def test_dry_run_with_a_budget_probes_this_machine_and_lists_the_runs_that_would_start(tmp_path, capsys):
    """The smoke run's class is probed here (a real run for a few seconds); it fits a day and not a second."""
    path = write(tmp_path, SMOKE_ENTRY)
    argv = ["--file", str(path), "--results", str(tmp_path / "r"), "--dry-run", "--hours"]
    assert campaign.main([*argv, "24"]) == 0
    assert "these runs would start: pendulum/prolonged/fifo/seed0/smoke" in capsys.readouterr().out
    assert campaign.main([*argv, "0.0001"]) == 0
    assert "these runs would start: none" in capsys.readouterr().out


def test_the_curiosity_thread_flag_is_taken_and_checked(tmp_path, capsys):
    with pytest.raises(SystemExit) as err:
        campaign.main(["--help"])
    assert err.value.code == 0 and "--curiosity-thread" in capsys.readouterr().out
    entries = campaign.load_campaign(write(tmp_path, SMOKE_ENTRY))
    with pytest.raises(ValueError, match="curiosity_thread must be true or false; got 'yes'"):
        campaign.train(entries, tmp_path / "results", workers=1, curiosity_thread="yes")
    assert not (tmp_path / "results").exists()
