"""Issue 12's verdict rules on synthetic inputs: each can come out either way.

Also the control settings of claim (g): they resolve to new configs while every shipped run keeps its
run id, and the report's side-by-side layout and seed counts.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from curiosity_paper import pendulum_claims, report, verdicts, views
from curiosity_paper.context import run_commit
from curiosity_paper.manifest import FIGURES_DIR, profile_figures_dir
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, is_compact
from curiosity_replay.experiments.runner import RunSpec

SHIPPED = Path(__file__).resolve().parents[1] / "paper" / "results"


# ------------------------------------------------------------------------------------------- (c)
@pytest.mark.parametrize(("stats", "expected"), [
    ({"hrb": (0.6, 0.55, 0.65), "mtr": (0.9, 0.85, 0.95), "hrbts": (0.4, 0.3, 0.5)}, verdicts.HOLDS),
    ({"hrb": (0.6, 0.55, 0.87), "mtr": (0.9, 0.85, 0.95), "hrbts": (0.4, 0.3, 0.5)}, verdicts.UNCLEAR),
    ({"hrb": (0.7, 0.65, 0.75), "mtr": (0.2, 0.15, 0.25), "hrbts": (0.4, 0.3, 0.5)}, verdicts.FAILS),
])
def test_claim_c_snapshot_rule_asks_whether_mtr_holds_the_largest_share(stats, expected):
    assert pendulum_claims.snapshot_share_verdict(stats) == expected


@pytest.mark.parametrize(("verdicts", "expected"), [
    ([verdicts.HOLDS, verdicts.HOLDS], verdicts.HOLDS),
    ([verdicts.HOLDS, verdicts.UNCLEAR], verdicts.UNCLEAR),
    ([verdicts.HOLDS, verdicts.FAILS], verdicts.FAILS),
    ([], verdicts.NOT_RUN),
])
def test_claim_c_holds_only_when_it_holds_at_every_snapshot(verdicts, expected):
    assert pendulum_claims.combine_snapshots(verdicts) == expected


# ------------------------------------------------------------------------------------------- (f)
@pytest.mark.parametrize(("per_seed", "expected"), [
    ({0: 0, 1: 0, 2: 0}, verdicts.HOLDS),
    ({0: 0, 1: 1, 2: 0}, verdicts.FAILS),   # one detection on one seed refutes "detects no boundaries"
    ({0: 2}, verdicts.FAILS),               # a count: one seed suffices
    ({0: 0}, verdicts.UNCLEAR),             # no detection on a single seed is not yet evidence
    ({}, verdicts.NOT_RUN),
])
def test_claim_f_detections_fail_on_any_boundary_of_any_seed(per_seed, expected):
    assert verdicts.detection_verdict(per_seed) == expected


def test_claim_f_tests_each_baseline_on_its_own():
    # HRBTS is clear above MTR but not above FIFO: under "beats both" it would pass, each on its own it fails.
    stats = {"fifo": (-700.0, -760.0, -640.0), "mtr": (-800.0, -820.0, -780.0),
             "hrbts": (-720.0, -740.0, -700.0), "hcb": (-790.0, -830.0, -750.0)}
    beats = pendulum_claims.beats_table(stats)
    assert beats == {("hrbts", "fifo"): False, ("hrbts", "mtr"): True, ("hcb", "fifo"): False, ("hcb", "mtr"): False}
    assert pendulum_claims.returns_verdict(beats) == verdicts.FAILS
    stats["hrbts"] = (-760.0, -790.0, -730.0)
    assert pendulum_claims.returns_verdict(pendulum_claims.beats_table(stats)) == verdicts.HOLDS
    assert pendulum_claims.returns_verdict({}) == verdicts.NOT_RUN


@pytest.mark.parametrize(("first", "second", "expected"), [
    (verdicts.HOLDS, verdicts.HOLDS, verdicts.HOLDS), (verdicts.FAILS, verdicts.HOLDS, verdicts.FAILS),
    (verdicts.HOLDS, verdicts.FAILS, verdicts.FAILS), (verdicts.UNCLEAR, verdicts.HOLDS, verdicts.UNCLEAR),
    (verdicts.NOT_RUN, verdicts.NOT_RUN, verdicts.NOT_RUN),
])
def test_claim_f_is_a_conjunction(first, second, expected):
    assert pendulum_claims.combine_halves(first, second) == expected


# ------------------------------------------------------------------------------------------- (g)
def _control(setting: str, detections: dict[int, list[int]], profile: str = "quick") -> report.ControlRuns:
    rows = [(s, step) for s, steps in detections.items() for step in steps]
    bounds = pd.DataFrame(rows, columns=["seed", "step"]) if rows else pd.DataFrame(columns=["seed", "step"])
    return report.ControlRuns(setting, load_config("pendulum", setting, profile), sorted(detections),
                              ["x"] * len(detections), bounds)


def test_false_detection_rate_is_per_100000_steps_of_the_stationary_stream():
    ctrl = _control("prolonged_stationary", {0: [], 1: [9000, 30000, 40000]})  # quick: T = 45 000
    rates = pendulum_claims.false_detection_rates(ctrl)
    assert rates[0] == 0.0 and rates[1] == pytest.approx(3 * 100_000 / 45_000)


def test_shifted_control_follows_only_when_the_first_detection_moves():
    original = load_config("pendulum", "prolonged", "quick").schedule.change_points  # (0, 6000, 36000)
    window = 3000
    follows = pendulum_claims.follows_shift(_control("prolonged_shifted", {0: [18100, 36100], 1: [6100, 18100, 36100],
                                                                   2: [36100]}), original, window)
    assert follows == {0: True, 1: False, 2: False}  # seed 1 fires at the old change; seed 2 misses 18 000


@pytest.mark.parametrize(("base", "rates", "follows", "expected"), [
    (verdicts.HOLDS, None, None, verdicts.HOLDS),                       # no control runs: unchanged
    (verdicts.HOLDS, {0: 0.0}, {0: True}, verdicts.HOLDS),
    (verdicts.HOLDS, {0: 0.0}, {0: False}, verdicts.FAILS),
    (verdicts.HOLDS, {0: 2.0}, {0: True}, verdicts.UNCLEAR),
    (verdicts.UNCLEAR, {0: 0.0}, {0: True}, verdicts.UNCLEAR),
])
def test_claim_g_control_rule(base, rates, follows, expected):
    assert pendulum_claims.control_verdict(base, rates, follows) == expected


# --------------------------------------------------------------------------------- control settings
def test_control_settings_are_new_configs_of_the_prolonged_setting():
    pro = load_config("pendulum", "prolonged", "paper")
    stat = load_config("pendulum", "prolonged_stationary", "paper")
    shift = load_config("pendulum", "prolonged_shifted", "paper")
    assert stat.setting == shift.setting == "prolonged"
    assert (stat.total_steps, stat.change_points, stat.values) == (150_000, (0,), (1.0,))
    assert (shift.total_steps, shift.change_points) == (150_000, (0, 60_000, 120_000))
    assert stat.detector == shift.detector == pro.detector and stat.curiosity == pro.curiosity
    assert len({pro.config_hash(), stat.config_hash(), shift.config_hash()}) == 3
    with pytest.raises(ValueError, match="does not exist for the frequent setting"):
        load_config("pendulum", "frequent", overrides={"schedule_variant": "stationary"})
    with pytest.raises(ValueError, match="drop one of them"):
        load_config("pendulum", "prolonged_shifted", overrides={"schedule_variant": "table4"})


#: Shipped runs trained before their profile's scale changed: they resolve with that scale given as overrides,
#: as paper/campaign.toml gives it (Walker2d's halved sizing run; the quick profile now runs Walker2d at 1.0).
RESCALED = {"8c91a0cc287b4321"}


def recorded_spec(meta: dict, extra: dict) -> RunSpec:
    """The RunSpec that ``run.json``'s ``meta`` records, with the overrides ``extra`` added."""
    overrides = {**meta.get("overrides", {}), **extra}
    return RunSpec(meta["env"], meta["setting"], meta["buffer"], meta["seed"], meta["profile"],
                   tuple(sorted(overrides.items())))


def test_every_shipped_run_still_resolves_to_its_run_id():
    dirs = sorted(p for p in SHIPPED.iterdir() if (p / "run.json").is_file())
    assert dirs, "no shipped runs found"
    for d in dirs:
        meta = json.loads((d / "run.json").read_text())
        if d.name in RESCALED:
            assert recorded_spec(meta, {}).run_id() != d.name, f"{d.name} resolves as recorded: drop it from RESCALED"
            scales = {key: meta["config"][key] for key in ("time_scale", "buffer_scale")}
            assert recorded_spec(meta, scales).run_id() == d.name, d.name
        else:
            assert recorded_spec(meta, {}).run_id() == d.name, d.name
        assert len(run_commit(meta)) == 40  # the sidecars' run_commits (was "None": a missing key)


def test_every_shipped_table_is_stored_compact():
    """A run copied in from an older checkout must be compacted first (`python -m curiosity_replay compact
    --results paper/results`): the same values in about half the bytes."""
    for d in sorted(p for p in SHIPPED.iterdir() if (p / "run.json").is_file()):
        run = ResultsStore(SHIPPED).load(d.name)
        for name in run.tables:
            assert is_compact(d / f"{name}.parquet", run.table(name)), f"{d.name}/{name}.parquet"


# -------------------------------------------------------------------------------------- seed gate
def _claim_on(seeds: dict[str, list[int]], verdict: str, gated_by: tuple[str, ...] | None = None) -> report.Claim:
    index = pd.DataFrame([(b, s) for b, ss in seeds.items() for s in ss], columns=["buffer", "seed"])
    none = pd.DataFrame()
    runs = report.SettingRuns(None, index, none, none, none)  # no context: the gate reads .index only
    return report.Claim("d", "text", verdict=verdict, gated_by=gated_by, runs=[runs])


def test_seed_gate_names_each_buffer_below_two_seeds_in_the_paper_order():
    claim = _claim_on({"mtr": [0, 1], "hrbts": [0], "fifo": [0]}, verdicts.HOLDS)
    report.gate_on_seeds(claim)
    assert claim.verdict == verdicts.UNCLEAR
    assert "for FIFO (1 seed), HRBTS (1 seed):" in claim.evidence[-1]
    assert claim.evidence[-1].endswith("would read: holds).")
    assert report.verdict_cell(claim) == "**inconclusive** (1 seed reads: holds)"  # the summary table's cell


@pytest.mark.parametrize(("seeds", "gated_by", "expected"), [
    ({"mtr": [0, 1], "hrbts": [0, 1]}, None, verdicts.FAILS),    # two seeds each: the verdict stands
    ({"mtr": [0, 1], "hrbts": [0]}, ("mtr",), verdicts.FAILS),    # the short buffer does not gate this claim
    ({"mtr": [0, 1], "hrbts": [0]}, ("hrbts",), verdicts.UNCLEAR),
])
def test_seed_gate_counts_only_the_gating_buffers(seeds, gated_by, expected):
    claim = _claim_on(seeds, verdicts.FAILS, gated_by)
    report.gate_on_seeds(claim)
    assert claim.verdict == expected and (expected == verdicts.UNCLEAR) == bool(claim.evidence)
    assert report.verdict_cell(claim) == (f"**{expected}**" if expected != verdicts.UNCLEAR
                                          else "**inconclusive** (1 seed reads: does not hold)")


# ------------------------------------------------------------------------------------ layout helpers
def test_seed_counts_state_unequal_counts_per_buffer():
    runs = pd.DataFrame({"buffer": ["fifo"] * 3 + ["hrb"] * 2, "seed": [0, 1, 2, 0, 1]})
    assert views.seed_counts(runs) == "seeds per buffer: FIFO 3, HRB 2"
    assert views.seed_counts(runs[runs["buffer"] == "fifo"]) == "3 seeds per buffer"
    with pytest.raises(ValueError, match="columns buffer and seed"):
        views.seed_counts(pd.DataFrame())


def test_phase_tables_both_put_the_late_phase_statistic_beside_the_mean():
    steps = np.array([0, 10, 20, 30])
    ev = pd.DataFrame({"buffer": "fifo", "seed": 0, "eval_task": 0, "step": steps, "episode": 0,
                       "return": [1.0, 2.0, 3.0, 10.0]})
    table = views.phase_tables_both(ev, [(0, 30, 0)])
    row = table.iloc[0]
    assert row["mean"] == pytest.approx(2.0) and row["end_mean"] == pytest.approx(10.0)  # last eval <= 30


def test_phase_evidence_names_each_seed_so_one_seed_alone_is_visible():
    frame = pd.DataFrame({"buffer": "hrbts", "seed": [2, 0, 1], "return": [-437.04, -301.2, -313.6]})
    assert verdicts.by_seed(frame) == "seed 0: -301.2, seed 1: -313.6, seed 2: -437.0"


def test_non_quick_profiles_render_into_their_own_folder():
    assert profile_figures_dir(FIGURES_DIR, "quick") == FIGURES_DIR
    assert profile_figures_dir(FIGURES_DIR, "paper") == FIGURES_DIR / "paper"


def test_report_covers_every_scale_unless_profiles_are_given():
    assert report.report_profiles("paper", None) == ["quick", "paper"]
    assert report.report_profiles("smoke", None) == ["smoke"]
    assert report.report_profiles("quick", "quick,smoke") == ["quick", "smoke"]


def _never(*args, **kw):
    raise AssertionError("a refused command line must not load any run")


@pytest.mark.parametrize("argv, says", [
    (["--profiles", ","], "--profiles ',': give at least one profile (paper, quick, smoke)"),
    (["--profiles", "quick,quick"], "--profiles 'quick,quick': 'quick' given twice; give each profile once"),
    (["--profiles", "quick,nope"], "--profiles 'quick,nope': unknown profile 'nope'; allowed: paper, quick, smoke"),
    (["--profile", "nope"], "--profile: unknown profile 'nope'; allowed: paper, quick, smoke"),
    (["--out", "{dir}"], "--out {dir}: is a directory; pass a file name, e.g. {dir}/REPRODUCTION.md"),
    (["--out", "{file}/x.md"], "--out {file}/x.md: its folder cannot be made (a file is in the way); pass a path "
                               "under a folder"),
    # Before: a report of 30 "not evaluated" sections, as if no run existed.
    (["--shipped", "{file}"], "--shipped {file}: is a file; pass the folder that holds the runs"),
    (["--shipped", "{dir}/nope"], "--shipped {dir}/nope: does not exist; pass the folder that holds the runs"),
    (["--results", "{file}"], "--results {file}: not a folder; pass a folder"),
])
def test_report_refuses_bad_profiles_and_outputs_before_loading_a_run(argv, says, monkeypatch, tmp_path, capsys):
    # Before: a traceback, a pandas error or an error only after every quick run was evaluated.
    monkeypatch.setattr(report, "build_report", _never)
    (tmp_path / "afile").write_text("x")
    fill = {"dir": str(tmp_path), "file": str(tmp_path / "afile")}
    out = ["--out", str(tmp_path / "rep.md")] if "--out" not in argv else []
    with pytest.raises(SystemExit) as exc:
        report.main([a.format(**fill) for a in argv] + out)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err == f"error: {says.format(**fill)}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"]


def test_every_table_of_the_report_ends_before_the_text_that_follows_it():
    """Markdown reads a text line right after a table as one more row: the report closes each table first."""
    assert report._tables_closed(["| a |", "|---|", "| 1 |", "Fewer seeds.", "", "| b |", ""]) == [
        "| a |", "|---|", "| 1 |", "", "Fewer seeds.", "", "| b |", ""]
    lines = Path("paper/REPRODUCTION.md").read_text().splitlines()
    joined = [i for i in range(1, len(lines)) if lines[i - 1].startswith("|") and lines[i]
              and not lines[i].startswith("|")]
    assert joined == [], f"paper/REPRODUCTION.md: a text line follows a table at lines {[i + 1 for i in joined]}"
