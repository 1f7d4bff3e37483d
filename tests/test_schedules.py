"""Schedules: the numbers of Appendix B Tables 2-4 (and SPEC §4.4-4.6) exactly, boundaries, sine, errors.

Every expected number below is copied from the paper's tables or from SPEC, never computed from the
module under test.
"""

from __future__ import annotations

import ast
import math
import os
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from curiosity_replay import paths
from curiosity_replay.tasks import schedules as S
from curiosity_replay.tasks import table_rows as R
from curiosity_replay.tasks.schedules import (
    ENVS,
    SETTINGS,
    SETTINGS_BY_ENV,
    FrequentSchedule,
    Phase,
    ProlongedSchedule,
    SineSchedule,
    make_schedule,
    nearest_task,
    scale_time,
    schedule_rows,
)
from curiosity_replay.tasks.table_rows import TableError

# --- Table 2 (prolonged), SPEC §4.4 and §2 j -----------------------------------------------------------
TABLE2 = {
    "pendulum": ([0, 20000, 120000], [1.0, 1.4, 1.8], 150000),
    "hopper": ([0, 50000, 350000], [0.75, 4.75, 8.75], 400000),
    "walker2d": ([0, 250000, 350000], [1.4, 7.4, 13.4], 400000),
}
METAWORLD = ([0, 50_000, 150_000], [0, 1, 2], 200_000)

# --- Table 3 (sine): "Max and Min Values" (printed swapped, SPEC §8.6), "Total no steps" ---------------
TABLE3 = {"pendulum": (1.0, 1.8, 150000), "hopper": (0.75, 8.75, 400000)}

# --- Table 4 (frequent), as printed -------------------------------------------------------------------
TABLE4_PRINTED = {
    "pendulum": (
        [0, 32275, 37275, 56602, 61602, 81694, 86694, 105977, 110977, 118155, 123155, 141158, 141158, 146158],
        [1.4, 1.0, 1.4, 1.8, 1.4, 1.0, 1.4, 1.0, 1.4, 1.8, 1.4, 1.8, 1.4],
        150000,
    ),
    "hopper": (
        [0, 86067, 98567, 150939, 163439, 217851, 230351, 282606, 295106, 315080, 327580, 376422, 388922],
        [4.75, 0.75, 4.75, 8.75, 4.75, 0.75, 4.75, 0.75, 4.75, 8.75, 4.75, 8.75, 4.75],
        400000,
    ),
}
# --- SPEC §4.6 as_run ---------------------------------------------------------------------------------
AS_RUN = {
    "pendulum": "0:1.4, 32275:1.0, 42274:1.4, 56602:1.8, 61601:1.4, 81694:1.0, 86693:1.4, 105977:1.0, "
                "110976:1.4, 118155:1.8, 123154:1.4, 141158:1.8, 146157:1.4",
    "hopper": "0:4.75, 86067:0.75, 111067:4.75, 150939:8.75, 163439:4.75, 217851:0.75, 230351:4.75, "
              "282606:0.75, 295106:4.75, 315080:8.75, 327580:4.75, 376422:8.75, 388922:4.75",
}
# --- SPEC §4.6 phases of Tables 8/9 (task numbers as printed, 1-based) ---------------------------------
PHASES = {
    ("pendulum", "table4"): [(56602, 61602, 3), (105977, 110977, 1), (123155, 141158, 2)],
    ("pendulum", "as_run"): [(56602, 61601, 3), (105977, 110976, 1), (123154, 141158, 2)],
    ("hopper", "table4"): [(86067, 98567, 1), (98567, 150939, 2), (315080, 327580, 3)],
    ("hopper", "as_run"): [(86067, 111067, 1), (111067, 150939, 2), (315080, 327580, 3)],
}
# --- SPEC §5.3 figure-caption snapshot times ----------------------------------------------------------
CAPTIONS = {
    ("pendulum", "prolonged", "table4"): [20000, 120000, 150000],  # Fig. 10
    ("hopper", "prolonged", "table4"): [50000, 350000, 400000],  # Fig. 11
    ("metaworld", "prolonged", "table4"): [50000, 150000, 200000],  # Fig. 15
    ("walker2d", "prolonged", "table4"): [250000, 350000, 400000],  # Fig. 16
    ("pendulum", "frequent", "table4"): [81694, 110977, 146158],  # Fig. 18
    ("pendulum", "frequent", "as_run"): [81694, 110976, 146157],  # Fig. 18 (as_run)
    ("hopper", "frequent", "table4"): [150939, 217851, 376422],  # Fig. 19
    ("hopper", "frequent", "as_run"): [150939, 217851, 376422],
}


def all_schedules():
    for env in ENVS:
        for setting in SETTINGS_BY_ENV[env]:
            for variant in ("table4", "as_run") if setting == "frequent" else ("table4",):
                yield make_schedule(env, setting, schedule_variant=variant)


def piecewise_schedules():
    return [s for s in all_schedules() if s.setting != "sine"]


def parse_segments(text):
    pairs = [p.split(":") for p in text.split(", ")]
    return [int(a) for a, _ in pairs], [float(b) for _, b in pairs]


# ---------------------------------------------------------------------------------------------------
# The tables, exactly
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("env", list(TABLE2))
def test_table2_prolonged_change_points_values_and_T(env):
    cps, values, total = TABLE2[env]
    s = ProlongedSchedule(env)
    assert list(s.change_points) == cps
    assert list(s.values) == values
    assert s.total_steps == total
    assert list(s.test_values) == values
    # the phases of Tables 5-7 are the schedule's windows (not Table 5's 30k/130k caption, SPEC §8.3)
    ends = cps[1:] + [total]
    assert [tuple(p) for p in s.phases] == [(a, b, i) for i, (a, b) in enumerate(zip(cps, ends))]
    assert [tuple(w) for w in s.windows] == list(zip(cps, ends))


def test_metaworld_prolonged_schedule_of_spec_2j():
    s = ProlongedSchedule("metaworld")
    cps, values, total = METAWORLD
    assert list(s.change_points) == cps and list(s.values) == values and s.total_steps == total
    assert s.task_names == ("reach-v3", "button-press-topdown-v3", "push-v3")
    assert [s.value(t) for t in (0, 49_999, 50_000, 149_999, 150_000, 199_999)] == [0, 0, 1, 1, 2, 2]
    assert all(isinstance(s.value(t), int) for t in (0, 100_000))
    assert s.values_array(np.array([0, 50_000, 150_000])).dtype == np.int64


def test_fig7_change_points_as_a_percentage_of_lifetime():
    """SPEC §5.3 Fig. 7: Pendulum 13.3 / 80 %, Hopper 12.5 / 87.5 %, Walker2d 62.5 / 87.5 %, Meta-World 25 / 75 %."""
    expected = {"pendulum": (13.3, 80.0), "hopper": (12.5, 87.5), "walker2d": (62.5, 87.5), "metaworld": (25.0, 75.0)}
    for env, pct in expected.items():
        s = ProlongedSchedule(env)
        got = tuple(100 * c / s.total_steps for c in s.change_points[1:])
        assert got == pytest.approx(pct, abs=0.05)


@pytest.mark.parametrize("env", list(TABLE4_PRINTED))
def test_table4_frequent_is_the_print_with_the_duplicate_removed(env):
    printed_cps, printed_values, total = TABLE4_PRINTED[env]
    dedup = sorted(set(printed_cps))
    s = FrequentSchedule(env)  # default variant
    assert s.variant == "table4"
    assert list(s.change_points) == dedup
    assert len(s.change_points) == len(printed_values) == 13
    assert list(s.values) == printed_values
    assert s.total_steps == total
    for c, v in zip(dedup, printed_values):
        assert s.value(c) == v


def test_table4_duplicate_is_only_pendulum_141158():
    cps = TABLE4_PRINTED["pendulum"][0]
    assert [c for c in set(cps) if cps.count(c) > 1] == [141158]
    assert len(set(TABLE4_PRINTED["hopper"][0])) == 13


def test_table4_exposures_of_spec_4_6():
    # Pendulum: l = 1.0 for 15 000 steps, 1.8 for 15 000, 1.4 for 120 000; Hopper 37 500 / 37 500 / 325 000.
    assert FrequentSchedule("pendulum").exposure == (15000, 120000, 15000)
    assert FrequentSchedule("hopper").exposure == (37500, 325000, 37500)
    assert FrequentSchedule("pendulum").dominant_task == 1
    assert FrequentSchedule("hopper").dominant_task == 1


@pytest.mark.parametrize("env", ["pendulum", "hopper"])
def test_as_run_variant_of_spec_4_6(env):
    cps, values = parse_segments(AS_RUN[env])
    s = FrequentSchedule(env, "as_run")
    assert list(s.change_points) == cps and list(s.values) == values
    # first burst doubled: 32275-42274 (Pendulum), 86067-111067 (Hopper, as Table 9)
    first_burst = s.change_points[2] - s.change_points[1]
    assert first_burst == {"pendulum": 9999, "hopper": 25000}[env]
    assert make_schedule(env, "frequent", schedule_variant="as_run").change_points == tuple(cps)


def test_as_run_pendulum_bursts_are_one_step_short():
    d, a = FrequentSchedule("pendulum"), FrequentSchedule("pendulum", "as_run")
    d_len = np.diff(d.change_points + (d.total_steps,))
    a_len = np.diff(a.change_points + (a.total_steps,))
    bursts = [i for i, v in enumerate(d.values) if v != 1.4]
    assert list(d_len[bursts]) == [5000] * 6
    assert list(a_len[bursts]) == [9999] + [4999] * 5


@pytest.mark.parametrize("key", list(PHASES))
def test_frequent_phases_of_tables_8_and_9(key):
    env, variant = key
    s = FrequentSchedule(env, variant)
    assert [tuple(p) for p in s.phases] == [(a, b, t - 1) for a, b, t in PHASES[key]]
    for p in s.phases:  # every phase lies inside one segment of its task
        assert set(s.task_ids(np.arange(p.start, p.end))) == {p.task}
    assert all(isinstance(p, Phase) for p in s.phases)


@pytest.mark.parametrize("env", list(TABLE3))
def test_table3_sine_formula_range_and_test_values(env):
    lo, hi, total = TABLE3[env]
    s = SineSchedule(env)
    assert s.total_steps == total and s.sine_freq == 1e-4 and s.freq == 1e-4
    assert s.test_values == {"pendulum": (1.0, 1.4, 1.8), "hopper": (0.75, 4.75, 8.75)}[env]  # min, mid, max
    assert (s.min_value, s.max_value) == (lo, hi)
    t = np.arange(total)
    v = s.values_array(t)
    expected = lo + (np.sin(1e-4 * t) + 1) / 2 * (hi - lo)
    np.testing.assert_allclose(v, expected, rtol=0, atol=1e-12)
    assert v.min() >= lo and v.max() <= hi
    assert v.max() > hi - 1e-6 and v.min() < lo + 1e-6  # both ends of the range are reached
    assert s.value(0) == pytest.approx((lo + hi) / 2)  # starts at the midpoint (SPEC §4.5)
    quarter = round(math.pi / 2 / 1e-4)  # sin(f t) = 1
    assert s.value(quarter) == pytest.approx(hi, abs=1e-6) and s.task_id(quarter) == 2
    assert s.value(3 * quarter) == pytest.approx(lo, abs=1e-6) and s.task_id(3 * quarter) == 0
    assert s.period == pytest.approx(62831.85, abs=0.01)
    assert s.change_points == () and s.values == () and s.phases == () and s.windows == ()


def test_sine_periods_in_T_match_spec_4_5():
    assert SineSchedule("pendulum").total_steps / SineSchedule("pendulum").period == pytest.approx(2.39, abs=0.005)
    assert SineSchedule("hopper").total_steps / SineSchedule("hopper").period == pytest.approx(6.37, abs=0.005)


def test_sine_task_id_is_the_nearest_test_value():
    s = SineSchedule("pendulum")
    t = np.arange(s.total_steps)
    v = s.values_array(t)
    ids = s.task_ids(t)
    assert np.array_equal(ids[v < 1.2 - 1e-9], np.zeros((v < 1.2 - 1e-9).sum()))
    mid = (v > 1.2 + 1e-9) & (v < 1.6 - 1e-9)
    assert (ids[mid] == 1).all() and (ids[v > 1.6 + 1e-9] == 2).all()
    assert set(ids) == {0, 1, 2}


def test_nearest_task_breaks_exact_ties_to_the_lower_index():
    # Hopper's test values are exact in binary, so 2.75 and 6.75 are exact midpoints.
    tv = (0.75, 4.75, 8.75)
    assert list(nearest_task([2.75, 6.75], tv)) == [0, 1]
    assert list(nearest_task([2.7500001, 6.7500001], tv)) == [1, 2]
    assert list(nearest_task([0.0, 4.75, 100.0], tv)) == [0, 1, 2]
    assert nearest_task(np.zeros((2, 3)), tv).shape == (2, 3)


def test_sine_frequency_is_configurable():
    s = SineSchedule("hopper", 2e-5)
    assert s.value(10_000) == pytest.approx(0.75 + (math.sin(0.2) + 1) / 2 * 8.0)
    assert make_schedule("pendulum", "sine", sine_freq=4e-5).freq == 4e-5


# ---------------------------------------------------------------------------------------------------
# Boundaries, vectorised = scalar
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("sched", piecewise_schedules(), ids=repr)
def test_task_change_takes_effect_at_the_change_point(sched):
    """Change point c: step c-1 has the old value, step c the new one (SPEC §3.0)."""
    for i, c in enumerate(sched.change_points):
        assert sched.value(c) == sched.values[i]
        assert sched.task_id(c) == sched.test_values.index(sched.values[i])
        if i:
            assert sched.value(c - 1) == sched.values[i - 1]
            assert sched.task_id(c - 1) == sched.test_values.index(sched.values[i - 1])
    assert sched.value(sched.total_steps - 1) == sched.values[-1]


@pytest.mark.parametrize("sched", list(all_schedules()), ids=repr)
def test_vectorised_matches_scalar(sched):
    rng = np.random.default_rng(0)
    steps = np.unique(np.concatenate([
        rng.integers(0, sched.total_steps, 3000),
        np.array([0, sched.total_steps - 1]),
        *[np.array([c - 1, c]) for c in sched.change_points if c > 0],
    ]))
    v = sched.values_array(steps)
    ids = sched.task_ids(steps)
    assert list(v) == [sched.value(int(t)) for t in steps]
    assert list(ids) == [sched.task_id(int(t)) for t in steps]
    assert ids.dtype == np.int64
    grid = steps[:12].reshape(3, 4)
    assert sched.values_array(grid).shape == (3, 4) and sched.task_ids(grid).shape == (3, 4)
    assert sched.values_array([]).shape == (0,)


def test_snapshot_times_hold_change_points_T_and_caption_times():
    for s in all_schedules():
        times = s.snapshot_times
        assert list(times) == sorted(set(times))
        assert 0 in times and s.total_steps in times
        assert set(s.change_points) <= set(times)
        assert set(CAPTIONS.get((s.env, s.setting, s.variant), [])) <= set(times)
    assert SineSchedule("pendulum").snapshot_times == (0, 150000)
    assert ProlongedSchedule("pendulum").snapshot_times == (0, 20000, 120000, 150000)


def test_dominant_task_of_spec_4_4():
    assert [ProlongedSchedule(e).dominant_task for e in ENVS] == [1, 1, 0, 1]


# ---------------------------------------------------------------------------------------------------
# Time scaling
# ---------------------------------------------------------------------------------------------------


def test_scale_time_rounds_half_up_exactly():
    assert scale_time(141158, 0.25) == 35290  # 35289.5 -> up
    assert scale_time(56602, 0.2) == 11320  # 11320.4
    assert scale_time(86067, 0.5) == 43034  # 43033.5 -> up
    assert scale_time(150000, 1.0) == 150000
    assert scale_time(3, 0.1) == 0  # 0.3
    with pytest.raises(ValueError, match="time_scale"):
        scale_time(10, 0)
    with pytest.raises(ValueError, match="non-negative integer"):
        scale_time(-1, 0.5)


@pytest.mark.parametrize("scale", [0.5, 0.2, 0.01])
def test_time_scale_scales_change_points_phases_and_snapshots_consistently(scale):
    for env, variant in PHASES:
        paper = FrequentSchedule(env, variant)
        s = FrequentSchedule(env, variant, time_scale=scale)
        assert s.total_steps == scale_time(paper.total_steps, scale)
        assert s.change_points == tuple(scale_time(c, scale) for c in paper.change_points)
        assert s.values == paper.values
        assert s.phases == tuple(Phase(scale_time(a, scale), scale_time(b, scale), k) for a, b, k in paper.phases)
        # phase bounds that were change points in the paper still are
        for p in s.phases:
            assert p.start in s.change_points
            assert p.end in s.change_points or p.end == s.total_steps
        assert set(s.snapshot_times) == {scale_time(t, scale) for t in paper.snapshot_times}


def test_time_scale_keeps_the_sine_periods():
    paper, quick = SineSchedule("hopper"), SineSchedule("hopper", time_scale=0.5)
    assert quick.total_steps == 200_000 and quick.freq == pytest.approx(2e-4)
    assert quick.value(50_000) == pytest.approx(paper.value(100_000))
    assert quick.total_steps / quick.period == pytest.approx(paper.total_steps / paper.period)


def test_time_scale_that_collapses_segments_is_an_error():
    with pytest.raises(ValueError, match="use a larger time_scale"):
        FrequentSchedule("pendulum", time_scale=1e-4)


# ---------------------------------------------------------------------------------------------------
# Errors
# ---------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("bad", [-1, 150000, 10**9])
def test_step_out_of_range_names_the_range(bad):
    s = ProlongedSchedule("pendulum")
    for f in (s.value, s.task_id):
        with pytest.raises(ValueError, match=r"\[0, 150000\)"):
            f(bad)
    with pytest.raises(ValueError, match=r"\[0, 150000\)"):
        SineSchedule("pendulum").value(bad)


@pytest.mark.parametrize("bad", [1.5, True, "3", None, 2.0])
def test_step_of_wrong_type(bad):
    for s in (ProlongedSchedule("hopper"), SineSchedule("hopper")):
        with pytest.raises(ValueError, match=r"integer env step in \[0, 400000\)"):
            s.value(bad)


def test_arrays_of_steps_are_checked():
    s = FrequentSchedule("pendulum")
    with pytest.raises(ValueError, match=r"150000.*\[0, 150000\)"):
        s.values_array(np.array([0, 5, 150000]))
    with pytest.raises(ValueError, match=r"-3"):
        s.task_ids([-3, 1])
    with pytest.raises(ValueError, match="dtype float64"):
        s.values_array(np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="dtype bool"):
        s.task_ids(np.array([True]))
    assert s.values_array(np.array([1, 2], dtype=np.uint32)).tolist() == [1.4, 1.4]
    assert s.value(np.int64(32275)) == 1.0


def test_settings_the_paper_did_not_run_name_what_exists():
    for env in ("walker2d", "metaworld"):
        for setting in ("frequent", "sine"):
            with pytest.raises(ValueError, match=f"{env} has: prolonged"):
                make_schedule(env, setting)
    with pytest.raises(ValueError, match="walker2d has: prolonged"):
        FrequentSchedule("walker2d")
    with pytest.raises(ValueError, match="metaworld has: prolonged"):
        SineSchedule("metaworld")


def test_unknown_names_list_the_allowed_values():
    with pytest.raises(ValueError, match="env must be one of 'pendulum', 'hopper', 'walker2d', 'metaworld'"):
        make_schedule("cartpole", "prolonged")
    with pytest.raises(ValueError, match="setting must be one of 'prolonged', 'frequent', 'sine'"):
        make_schedule("pendulum", "burst")
    with pytest.raises(ValueError, match="schedule_variant must be one of 'table4', 'as_run'"):
        FrequentSchedule("pendulum", "table5")
    with pytest.raises(ValueError, match="frequent setting"):
        ProlongedSchedule("pendulum", variant="as_run")
    with pytest.raises(ValueError, match="frequent setting"):
        make_schedule("hopper", "sine", schedule_variant="as_run")
    with pytest.raises(ValueError, match="sine setting only"):
        make_schedule("hopper", "prolonged", sine_freq=1e-4)
    for bad in (0, -1e-4, float("nan"), "1e-4", True):
        with pytest.raises(ValueError, match="sine_freq"):
            SineSchedule("pendulum", bad)
    for bad in (0, 1.5, -0.1, float("inf"), "0.5"):
        with pytest.raises(ValueError, match=r"time_scale must be a finite number in \(0.0, 1.0\]; got .*; 1 = the"):
            ProlongedSchedule("pendulum", time_scale=bad)


def test_every_setting_and_env_is_covered():
    assert SETTINGS == ("prolonged", "frequent", "sine")
    assert {(s.env, s.setting) for s in all_schedules()} == {
        (e, st) for e in ENVS for st in SETTINGS_BY_ENV[e]
    } == {("pendulum", "prolonged"), ("pendulum", "frequent"), ("pendulum", "sine"), ("hopper", "prolonged"),
          ("hopper", "frequent"), ("hopper", "sine"), ("walker2d", "prolonged"), ("metaworld", "prolonged")}


# ---------------------------------------------------------------------------------------------------
# The tables are the one source (issue 16)
# ---------------------------------------------------------------------------------------------------

HYPERPARAMS = Path(__file__).resolve().parents[1] / "paper" / "hyperparams"


def _toml(name):
    return tomllib.loads((HYPERPARAMS / name).read_text())


@pytest.fixture
def tables(tmp_path, monkeypatch):
    """A writable copy of paper/hyperparams selected through $CURIOSITY_REPLAY_PAPER_DIR."""
    dst = tmp_path / "paper" / "hyperparams"
    shutil.copytree(HYPERPARAMS, dst)
    monkeypatch.setenv(paths.PAPER_DIR_ENV, str(tmp_path / "paper"))
    return dst


def _edit(path, old, new):
    text = path.read_text()
    assert old in text, f"{old!r} not in {path}"
    path.write_text(text.replace(old, new, 1))


def test_module_constants_are_the_tables_rows():
    t2, t3, t4, mw = (_toml(f) for f in ("table2_prolonged.toml", "table3_sine.toml", "table4_frequent.toml",
                                         "metaworld_prolonged.toml"))
    prolonged = {**t2, **mw}
    for env in ENVS:
        sec = prolonged[env]
        assert S.TOTAL_STEPS[env] == sec["total_no_steps"]
        assert S.PARAM_NAMES[env] == sec["environment_variable_changed"]
        assert S.PROLONGED_SEGMENTS[env] == (tuple(sec["variable_changed_at"]), tuple(sec["changed_variable_value"]))
        assert S.TEST_VALUES[env] == tuple(sorted(set(sec["changed_variable_value"])))
    for env in ("pendulum", "hopper"):
        assert S.TEST_VALUES[env] == tuple(t3[env]["test_values"])
        assert S.SINE_FREQS[env] == t3[env]["sine_freq"]
        assert (SineSchedule(env).min_value, SineSchedule(env).max_value) == tuple(t3[env]["min_and_max_values"])
        for variant, sec in (("table4", t4[env]), ("as_run", t4[env]["as_run"])):
            assert S.FREQUENT_SEGMENTS[(env, variant)] == (tuple(sec["variable_changed_at"]),
                                                           tuple(sec["changed_variable_value"]))
    assert S.METAWORLD_TASKS == tuple(mw["metaworld"]["task_names"])
    assert S.SETTINGS_BY_ENV == {e: tuple(s for s in SETTINGS if (e, s) in S.HYPERPARAM_FILES) for e in ENVS}
    # the types a run's config (and so its run id) is written with: int steps, float values, int task indices
    assert all(type(v) is float for e in ("pendulum", "hopper", "walker2d") for v in S.TEST_VALUES[e])
    assert all(type(v) is int for v in S.TEST_VALUES["metaworld"])


def test_controls_are_edits_of_the_prolonged_table():
    cps, values = S.PROLONGED_SEGMENTS["pendulum"]
    assert S.PROLONGED_CONTROL_SEGMENTS[("pendulum", "stationary")] == ((0,), (1.0,)) == (cps[:1], values[:1])
    assert S.PROLONGED_CONTROL_SEGMENTS[("pendulum", "shifted")] == ((0, 60_000, 120_000), (1.0, 1.4, 1.8))
    assert ProlongedSchedule("pendulum", variant="shifted").change_points == (0, 60_000, 120_000)


@pytest.mark.parametrize("env", ENVS)
def test_first_task_is_the_prolonged_first_window_alone(env):
    """The sizing check's stream: the first task of Table 2, for exactly its window (T = first change point)."""
    cps, values = S.PROLONGED_SEGMENTS[env]
    for scale in (1.0, 0.5):
        s = ProlongedSchedule(env, variant="first_task", time_scale=scale)
        assert s.change_points == (0,)
        assert s.total_steps == scale_time(cps[1], scale)
        assert s.phases == (Phase(0, s.total_steps, s.test_values.index(values[0])),)
        assert {s.value(0), s.value(s.total_steps - 1)} == {values[0]}


def test_caption_snapshot_times_are_change_points_or_T():
    for (env, setting, variant), times in S.CAPTION_SNAPSHOT_TIMES.items():
        s = make_schedule(env, setting, schedule_variant=variant)
        assert set(times) <= {*s.change_points, s.total_steps}, (env, setting, variant)


def test_schedules_module_holds_no_number_the_tables_print():
    """Every numeric literal of schedules.py outside the caption times is not a table number."""
    printed: set[float] = set()

    def collect(x):
        if isinstance(x, dict):
            for k, v in x.items():
                if k not in ("batch_size", "hidden_layer", "max_steps_per_episode") and not k.startswith(
                        ("sac_", "mtr_", "eval_", "warmup", "curiosity_", "n_", "total_buffer", "fifo", "no_of",
                         "forward", "action")):
                    collect(v)
        elif isinstance(x, list):
            for v in x:
                collect(v)
        elif isinstance(x, (int, float)) and not isinstance(x, bool):
            printed.add(x)

    for f in sorted(HYPERPARAMS.glob("*.toml")):
        collect(_toml(f.name))
    printed -= {0, 1, 2}  # task indices, also every loop's and formula's 0, 1, 2
    source = Path(S.__file__).read_text()
    tree = ast.parse(source)
    skip: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, "id", "") == "CAPTION_SNAPSHOT_TIMES":
            skip.update(id(n) for n in ast.walk(node))
    found = [(n.lineno, n.value) for n in ast.walk(tree)
             if isinstance(n, ast.Constant) and id(n) not in skip and not isinstance(n.value, bool)
             and isinstance(n.value, (int, float)) and n.value in printed]
    assert not found, f"schedules.py repeats numbers of paper/hyperparams: {found}"
    assert 150_000 in printed and 141158 in printed and 1e-4 in printed and 13.4 in printed  # the scan sees them


def test_schedules_follow_the_tables_of_the_paper_dir(tables):
    _edit(tables / "table4_frequent.toml", "0, 86067, 111067,", "0, 86067, 111069,")
    _edit(tables / "table2_prolonged.toml", "variable_changed_at = [0, 20000, 120000]",
          "variable_changed_at = [0, 30000, 130000]")
    assert FrequentSchedule("hopper", "as_run").change_points[2] == 111069
    assert FrequentSchedule("hopper", "as_run").phases[0] == Phase(86067, 111069, 0)
    assert ProlongedSchedule("pendulum").change_points == (0, 30000, 130000)
    assert ProlongedSchedule("pendulum", variant="shifted").change_points == (0, 60000, 130000)
    # a second edit of the same file is read again (the cache follows the file's version)
    _edit(tables / "table2_prolonged.toml", "[0, 30000, 130000]", "[0, 40000, 130000]")
    assert ProlongedSchedule("pendulum").change_points == (0, 40000, 130000)
    assert schedule_rows("pendulum", "prolonged").path == tables / "table2_prolonged.toml"


def test_tables_are_read_once_per_version(tables, monkeypatch):
    schedule_rows("hopper", "prolonged")
    reads = []
    real = R.tomllib.load
    monkeypatch.setattr(R.tomllib, "load", lambda fh: reads.append(fh.name) or real(fh))
    for _ in range(3):
        ProlongedSchedule("hopper")
        SineSchedule("pendulum")
    assert reads == []


TABLE_ERRORS = [
    ("table2_prolonged.toml", "total_no_steps = 150000 ", "# total_no_steps = 150000 ",
     r"table2_prolonged.toml \[pendulum\]: missing row 'total_no_steps'"),
    ("table2_prolonged.toml", "total_no_steps = 150000", "total_no_steps = 30000",
     r"\[pendulum\]: variable_changed_at = \[0, 20000, 120000\]: must be strictly increasing .* below "
     r"total_no_steps = 30000"),
    ("table2_prolonged.toml", "total_no_steps = 150000", "total_no_steps = 1.5e5",
     r"\[pendulum\]: total_no_steps = 150000.0: must be an integer"),
    ("table4_frequent.toml", "118155, 123155, 141158, 146158]", "118155, 123155, 141158, 141158, 146158]",
     r"table4_frequent.toml \[pendulum\]: variable_changed_at = .*must be strictly increasing"),
    ("table4_frequent.toml", "changed_variable_value = [1.4, 1.0,", "changed_variable_value = [1.0,",
     r"\[pendulum\]: changed_variable_value = .*one per change point \(variable_changed_at has 13\)"),
    ("table4_frequent.toml", "1.4, 1.8, 1.4, 1.8, 1.4]\n\n[hopper]", "1.4, 1.8, 1.4, 1.8, 1.5]\n\n[hopper]",
     r"\[pendulum.as_run\]: changed_variable_value visits .* both variants must visit the same three tasks"),
    ("table4_frequent.toml", "changed_variable_value = [4.75, 0.75,", 'changed_variable_value = ["4.75", 0.75,',
     r"\[hopper\]: changed_variable_value = \['4.75'.*list of finite numbers"),
    ("table3_sine.toml", "min_and_max_values = [1.0, 1.8]", "min_and_max_values = [1.8, 1.0]",
     r"table3_sine.toml \[pendulum\]: min_and_max_values = \[1.8, 1.0\]: must be \[min, max\] with min < max"),
    ("table3_sine.toml", "test_values = [1.0, 1.4, 1.8]", "test_values = [1.0, 1.8]",
     r"\[pendulum\]: test_values = \[1.0, 1.8\]: must be \[min, mid, max\] of min_and_max_values"),
    ("table3_sine.toml", "sine_freq = 1e-4 ", "sine_freq = -1e-4 ", r"\[pendulum\]: sine_freq = -0.0001: must be"),
    ("table3_sine.toml", "min_and_max_values = [0.75, 8.75]", "min_and_max_values = [0.5, 8.75]",
     r"\[hopper\]: test_values = \[0.75, 4.75, 8.75\]: must be \[min, mid, max\]"),
    ("table3_sine.toml", "test_values = [0.75, 4.75, 8.75]", "test_values = [0.75, 4.5, 8.75]",
     r"table3_sine.toml \[hopper\] and .*table2_prolonged.toml \[hopper\] disagree on the test values"),
    ("table2_prolonged.toml", 'environment_variable_changed = "length"', 'environment_variable_changed = "mass"',
     r"\[pendulum\]: environment_variable_changed = 'mass': must be one of length, power, task"),
    ("metaworld_prolonged.toml", '"reach-v3", "button-press-topdown-v3", "push-v3"', '"reach-v3"',
     r"metaworld_prolonged.toml \[metaworld\]: task_names = \['reach-v3'\]: must list one task name per task"),
    ("metaworld_prolonged.toml", "changed_variable_value = [0, 1, 2]", "changed_variable_value = [0, 1.0, 2]",
     r"\[metaworld\]: changed_variable_value = \[0, 1.0, 2\]: must be a list of integer task indices"),
    ("table4_frequent.toml", "[pendulum.as_run]", "[pendulum.as_ran]", r"\[pendulum\]: missing row 'as_run'"),
    ("table2_prolonged.toml", "[walker2d]", "[walker]", r"table2_prolonged.toml: missing section \[walker2d\]"),
    ("table2_prolonged.toml", "batch_size = 512", "batch_size = = 512", r"table2_prolonged.toml: not valid TOML"),
]


@pytest.mark.parametrize(("file", "old", "new", "pattern"), TABLE_ERRORS)
def test_a_missing_or_malformed_row_names_the_file_section_and_row(tables, file, old, new, pattern):
    _edit(tables / file, old, new)
    with pytest.raises(TableError, match=pattern):
        S.paper_tables()
    with pytest.raises(ValueError, match=pattern):  # every schedule: the tables are checked as one set
        ProlongedSchedule("hopper")


def test_a_missing_table_names_the_file_and_the_fix(tables):
    (tables / "table3_sine.toml").unlink()
    with pytest.raises(TableError, match=r"table3_sine.toml: file not found.*CURIOSITY_REPLAY_PAPER_DIR"):
        SineSchedule("pendulum")


def test_a_wheel_layout_reads_the_packaged_tables(tmp_path):
    """An installed package (no checkout around it) reads curiosity_replay/_paper/hyperparams."""
    site = tmp_path / "site"
    # Only what the import needs (the package __init__ files re-export every room, torch included): the
    # paths module and this one, laid out as pip installs them.
    pkg = site / "curiosity_replay"
    (pkg / "tasks").mkdir(parents=True)
    for init in (pkg / "__init__.py", pkg / "tasks" / "__init__.py"):
        init.write_text("")
    shutil.copy(paths.__file__, pkg / "paths.py")
    shutil.copy(S.__file__, pkg / "tasks" / "schedules.py")
    shutil.copy(R.__file__, pkg / "tasks" / "table_rows.py")
    shutil.copytree(HYPERPARAMS, pkg / "_paper" / "hyperparams")
    _edit(site / "curiosity_replay" / "_paper" / "hyperparams" / "table2_prolonged.toml",
          "variable_changed_at = [0, 250000, 350000]", "variable_changed_at = [0, 250000, 360000]")
    env = {k: v for k, v in os.environ.items() if k != paths.PAPER_DIR_ENV}
    env["PYTHONPATH"] = str(site)
    out = subprocess.run([sys.executable, "-c", "from curiosity_replay.tasks import schedules as s; "
                          "print(s.schedule_rows('walker2d', 'prolonged').path); "
                          "print(s.ProlongedSchedule('walker2d').change_points)"],
                         capture_output=True, text=True, cwd=tmp_path, env=env)
    assert out.returncode == 0, out.stderr
    where, cps = out.stdout.splitlines()
    assert Path(where) == site / "curiosity_replay" / "_paper" / "hyperparams" / "table2_prolonged.toml"
    assert cps == "(0, 250000, 360000)"


def test_table_rows_accept_numpy_numbers_as_the_validation_family_does():
    """The table reader uses ``validation.is_int`` / ``is_real``: numpy integers and floats count (they are
    normalised to Python ints and floats), bools do not."""
    cps, vals = R._segments({"variable_changed_at": [np.int64(0), np.int32(100)],
                             "changed_variable_value": [1.0, np.float32(1.25)]}, "t", 200, task_indices=False)
    assert cps == (0, 100) and all(type(c) is int for c in cps) and vals == (1.0, 1.25)
    _, tasks = R._segments({"variable_changed_at": [0, 5], "changed_variable_value": [np.int64(0), np.uint8(1)]},
                           "t", 10, task_indices=True)
    assert tasks == (0, 1) and all(type(t) is int for t in tasks)
    for bad in ([0, True], [False, 5]):
        with pytest.raises(R.TableError, match="variable_changed_at"):
            R._segments({"variable_changed_at": bad, "changed_variable_value": [1.0, 1.2]}, "t", 10,
                        task_indices=False)
