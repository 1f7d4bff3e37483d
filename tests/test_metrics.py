"""Metrics (SPEC §2 v, §5.2, §7) on tiny hand-computed frames: exact numbers, so every test can fail."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from curiosity_replay.analysis import stats
from curiosity_replay.analysis.metrics import (
    BAND_COLUMNS,
    composition_shares,
    curve_bands,
    detection_scores,
    detection_table,
    eval_curve,
    evenness,
    evenness_table,
    forgetting,
    min_share_ratio,
    phase_table,
    smoothed,
    task_average,
)

# --------------------------------------------------------------------------------------------------
# Evaluation frames
# --------------------------------------------------------------------------------------------------


def eval_frame() -> pd.DataFrame:
    """Buffers 'hrb' (listed first) and 'fifo'; seeds 0, 1; eval tasks 0, 1; steps 0, 10, …, 40; two episodes
    with returns base ± 1, so the episode mean is base = e + 100·task + 4·seed ('fifo': the negative)."""
    rows = []
    for buffer, sign in (("hrb", 1.0), ("fifo", -1.0)):
        for seed in (0, 1):
            for task in (0, 1):
                for step in (0, 10, 20, 30, 40):
                    base = sign * (step + 100 * task + 4 * seed)
                    for episode, delta in enumerate((-1.0, 1.0)):
                        rows.append({"run_id": f"{buffer}-{seed}", "buffer": buffer, "seed": seed, "step": step,
                                     "eval_task": task, "task_value": 1.0 + 0.4 * task, "episode": episode,
                                     "return": base + delta, "success": False})
    return pd.DataFrame(rows)


PHASES = [(0, 20, 0), (20, 40, 1)]


def test_eval_curve_averages_episodes():
    curve = eval_curve(eval_frame())
    assert list(curve.columns) == ["buffer", "seed", "eval_task", "step", "return"]
    assert len(curve) == 2 * 2 * 2 * 5
    assert curve["buffer"].iloc[0] == "hrb"  # order of first appearance
    row = curve[(curve.buffer == "hrb") & (curve.seed == 1) & (curve.eval_task == 1) & (curve.step == 30)]
    assert row["return"].item() == 134.0


def test_task_average_is_the_mean_over_test_tasks_per_seed_and_step():
    avg = task_average(eval_curve(eval_frame()))
    assert list(avg.columns) == ["buffer", "seed", "step", "return"]
    assert list(dict.fromkeys(avg["buffer"])) == ["hrb", "fifo"] and len(avg) == 2 * 2 * 5
    row = avg[(avg.buffer == "fifo") & (avg.seed == 1) & (avg.step == 30)].iloc[0]
    assert row["return"] == -(30 + 50 + 4)  # tasks 0 and 1: base 34 and 134


def test_curve_bands_put_the_mean_over_seeds_and_its_bootstrap_band_beside_each_seed():
    curve = eval_curve(eval_frame())
    curve.loc[(curve.buffer == "hrb") & (curve.seed == 1) & (curve.step == 40), "return"] += 7.0
    bands = curve_bands(curve)
    assert list(bands.columns) == [*curve.columns, *BAND_COLUMNS]
    pd.testing.assert_frame_equal(bands[list(curve.columns)], curve)  # rows and values unchanged
    at = bands[(bands.buffer == "hrb") & (bands.eval_task == 0) & (bands.step == 40)]
    assert len(at) == 2 and at["n_seeds"].tolist() == [2, 2]
    want = stats.bootstrap_mean_ci(np.array([40.0, 51.0]))
    assert tuple(at[["mean_over_seeds", "band_low", "band_high"]].iloc[0]) == want
    assert want[0] == 45.5 and want[1] < want[2]
    # a step only one seed reached: its value, no spread
    one = curve[~((curve.seed == 1) & (curve.step == 40))]
    row = curve_bands(one).query("buffer == 'fifo' and eval_task == 1 and step == 40").iloc[0]
    assert (row["mean_over_seeds"], row["band_low"], row["band_high"], row["n_seeds"]) == (-140, -140, -140, 1)
    by_buffer = curve_bands(task_average(curve), by=("buffer",))
    assert by_buffer.groupby(["buffer", "step"])["mean_over_seeds"].nunique().eq(1).all()
    with pytest.raises(ValueError, match="several rows"):
        curve_bands(curve, by=("buffer",))


def test_phase_table_mean_over_window_then_population_std():
    table = phase_table(eval_frame(), PHASES)
    assert list(table.columns) == ["phase", "phase_task", "eval_task", "buffer", "mean", "std", "n_seeds"]
    assert table[["phase", "phase_task", "eval_task", "buffer"]].values.tolist() == [
        [1, 1, 1, "hrb"], [1, 1, 1, "fifo"], [1, 1, 2, "hrb"], [1, 1, 2, "fifo"],
        [2, 2, 1, "hrb"], [2, 2, 1, "fifo"], [2, 2, 2, "hrb"], [2, 2, 2, "fifo"]]
    # Phase 1 [0, 20): steps 0, 10 -> seed 0 mean 5, seed 1 mean 9 (task 1); +100 for task 2.
    # Phase 2 [20, 40): steps 20, 30 (40 is excluded) -> 25 and 29.
    assert table["mean"].tolist() == [7.0, -7.0, 107.0, -107.0, 27.0, -27.0, 127.0, -127.0]
    assert table["std"].tolist() == [2.0] * 8  # ddof 0: |9 - 5| / 2
    assert table["n_seeds"].tolist() == [2] * 8


def test_phase_table_end_statistic_ddof_and_buffer_order():
    table = phase_table(eval_frame(), PHASES, stat="end", std_ddof=1, buffers=["fifo", "hrb"])
    assert table["buffer"].tolist()[:2] == ["fifo", "hrb"]
    # Phase 1 end 20: the evaluation at step 20 (at or before the end) -> 20 and 24; phase 2 end 40 -> 40, 44.
    assert table["mean"].tolist() == [-22.0, 22.0, -122.0, 122.0, -42.0, 42.0, -142.0, 142.0]
    assert table["std"].tolist() == pytest.approx([math.sqrt(8.0)] * 8)


def test_phase_table_selects_buffers_and_rejects_empty_windows():
    only = phase_table(eval_frame(), PHASES, buffers=["fifo"])
    assert set(only["buffer"]) == {"fifo"} and len(only) == 4
    with pytest.raises(ValueError, match="contains no evaluation"):
        phase_table(eval_frame(), [(41, 45, 0)])
    with pytest.raises(ValueError, match="contains no evaluation"):
        phase_table(eval_frame(), [(11, 19, 0)])  # between evaluation times
    with pytest.raises(ValueError, match="not in the eval frame"):
        phase_table(eval_frame(), PHASES, buffers=["mtr"])
    with pytest.raises(ValueError, match="stat"):
        phase_table(eval_frame(), PHASES, stat="median")



@pytest.mark.parametrize("ddof", [-1, True, 1.0])
def test_phase_table_refuses_a_std_ddof_that_is_not_an_int_from_zero(ddof):
    # -1 divided by n + 1 (a std below the population std); True gave the sample std.
    with pytest.raises(ValueError, match="std_ddof must be an integer >= 0"):
        phase_table(eval_frame(), PHASES, std_ddof=ddof)

@pytest.mark.parametrize("phase", [(0, 19.5, 0), (0, 20, 0.5), (True, 20, 0), (0, 20), (0, 20, 0, 1), ("0", 20, 0)])
def test_phase_table_refuses_phases_that_are_not_three_whole_numbers(phase):
    # int() truncated an end of 19.5 to 19 and a task of 0.5 to 0; a pair raised an unpacking error.
    with pytest.raises(ValueError, match="phase 1"):
        phase_table(eval_frame(), [phase])


def test_phase_table_takes_whole_float_bounds_as_their_integers():
    as_floats = [tuple(float(v) for v in phase) for phase in PHASES]
    pd.testing.assert_frame_equal(phase_table(eval_frame(), as_floats), phase_table(eval_frame(), PHASES))


def test_frames_mixing_runs_under_one_key_are_rejected():
    frame = eval_frame()
    frame.loc[frame.index[:3], "run_id"] = "other"
    with pytest.raises(ValueError, match="runs for buffer"):
        eval_curve(frame)


# --------------------------------------------------------------------------------------------------
# Smoothing and forgetting
# --------------------------------------------------------------------------------------------------


def forgetting_frame() -> pd.DataFrame:
    returns = {0: [0.0, 10.0, 20.0, 30.0, 5.0, 2.0], 1: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]}
    rows = [{"buffer": "hrb", "seed": 3, "eval_task": task, "step": 10 * i, "episode": 0, "return": r}
            for task, rs in returns.items() for i, r in enumerate(rs)]
    return pd.DataFrame(rows)


def test_smoothed_is_trailing_mean_of_last_three():
    sm = smoothed(eval_curve(forgetting_frame()))
    task0 = sm[sm.eval_task == 0]
    assert task0["step"].tolist() == [0, 10, 20, 30, 40, 50]
    assert task0["smoothed"].tolist() == pytest.approx([0.0, 5.0, 10.0, 20.0, 55.0 / 3, 37.0 / 3])
    assert task0["return"].tolist() == [0.0, 10.0, 20.0, 30.0, 5.0, 2.0]


def test_forgetting_on_a_tiny_curve():
    exposures = {0: [(0, 10), (20, 30)], 1: [(10, 20), (30, 50)]}
    out = forgetting(forgetting_frame(), exposures, total_steps=50)
    assert list(out.columns) == ["buffer", "seed", "eval_task", "end", "forgetting"]
    assert out[["buffer", "seed", "eval_task", "end"]].values.tolist() == [["hrb", 3, 0, 30]]  # task 1 ends at T
    # p̄(30) = (10 + 20 + 30)/3 = 20; p̄(50) = (30 + 5 + 2)/3 = 37/3.
    assert out["forgetting"].item() == pytest.approx(20.0 - 37.0 / 3)
    raw = forgetting(forgetting_frame(), exposures, total_steps=50, window=1)
    assert raw["forgetting"].item() == 28.0
    assert forgetting(forgetting_frame(), {1: [(0, 50)]}, total_steps=50).empty


@pytest.mark.parametrize(("exposures", "total_steps", "match"), [
    ({0: [(0, 10.5)]}, 50, "task 0's exposure window must be whole numbers"),
    ({0: [(0, 10, 20)]}, 50, "task 0's exposure window must be a pair"),
    ({0.5: [(0, 10)]}, 50, "task ids must be whole numbers"),
    ({0: [(0, 10)]}, 50.5, "total_steps must be an integer"),
    ({0: [(0, 10)]}, 0, "total_steps must be an integer >= 1"),
])
def test_forgetting_refuses_fractional_windows_tasks_and_lengths(exposures, total_steps, match):
    # int() truncated each of these: an end of 10.5 read as 10, T = 50.5 as 50.
    with pytest.raises(ValueError, match=match):
        forgetting(forgetting_frame(), exposures, total_steps=total_steps)


# --------------------------------------------------------------------------------------------------
# Composition and evenness
# --------------------------------------------------------------------------------------------------


def comp_frame() -> pd.DataFrame:
    rows = [
        # hrb at step 100: front holds 10 of task 1; the reservoir 30 of task 0 and 10 of task 1.
        ("hrb", 0, 100, "fifo", True, 1, 10),
        ("hrb", 0, 100, "long", False, 0, 30),
        ("hrb", 0, 100, "long", False, 1, 10),
        # hrb at step 50: only the front holds data.
        ("hrb", 0, 50, "fifo", True, 0, 8),
        # plain FIFO baseline: one part, the whole buffer.
        ("fifo", 0, 100, "fifo", True, 0, 5),
        ("fifo", 0, 100, "fifo", True, 1, 15),
    ]
    frame = pd.DataFrame(rows, columns=["buffer", "seed", "step", "part", "is_fifo", "task", "count"])
    frame["mean_step"] = 0.0
    frame["mean_cur"] = math.nan
    return frame


def shares_of(table: pd.DataFrame, buffer: str, step: int) -> list[float]:
    return table[(table.buffer == buffer) & (table.step == step)]["share"].tolist()


def test_composition_shares_views_and_fifo_fallback():
    non_fifo = composition_shares(comp_frame())
    assert list(non_fifo.columns) == ["buffer", "seed", "step", "task", "count", "share"]
    assert shares_of(non_fifo, "hrb", 100) == [0.75, 0.25]
    assert shares_of(non_fifo, "fifo", 100) == [0.25, 0.75]  # fallback: FIFO-only buffer = whole buffer
    assert all(math.isnan(s) for s in shares_of(non_fifo, "hrb", 50))  # empty non-FIFO part
    assert non_fifo[(non_fifo.buffer == "hrb") & (non_fifo.step == 50)]["count"].tolist() == [0, 0]
    whole = composition_shares(comp_frame(), view="whole")
    assert shares_of(whole, "hrb", 100) == [0.6, 0.4]
    assert shares_of(whole, "hrb", 50) == [1.0, 0.0]
    assert shares_of(whole, "fifo", 100) == [0.25, 0.75]


def test_composition_shares_fills_missing_tasks_and_rejects_unlisted_ones():
    filled = composition_shares(comp_frame(), tasks=[0, 1, 2])
    snap = filled[(filled.buffer == "hrb") & (filled.step == 100)]
    assert snap["task"].tolist() == [0, 1, 2]
    assert snap["count"].tolist() == [30, 10, 0]
    assert snap["share"].tolist() == [0.75, 0.25, 0.0]
    with pytest.raises(ValueError, match="not in tasks"):
        composition_shares(comp_frame(), tasks=[1])
    with pytest.raises(ValueError, match="view"):
        composition_shares(comp_frame(), view="front")



@pytest.mark.parametrize("count, what", [(-5, "negative"), (0.6, "fraction"), (np.nan, "NaN")])
def test_composition_shares_refuse_counts_that_are_not_whole_numbers(count, what):
    # A negative count gave shares -1.0 and 2.0; fractional counts were truncated to 0 (shares NaN).
    comp = comp_frame()
    comp["count"] = comp["count"].astype(np.float64)
    comp.loc[0, "count"] = count
    with pytest.raises(ValueError, match="whole numbers >= 0"):
        composition_shares(comp)
    with pytest.raises(ValueError, match="whole numbers"):
        composition_shares(comp_frame().assign(count=True))
    whole = comp_frame().assign(count=lambda f: f["count"].astype(np.float64))  # 3.0 is a count
    pd.testing.assert_frame_equal(composition_shares(whole), composition_shares(comp_frame()))

def test_evenness_and_min_share_ratio():
    assert evenness([1 / 3, 1 / 3, 1 / 3], 3) == pytest.approx(1.0)
    assert evenness([1.0, 0.0], 2) == 0.0
    assert evenness([1.0], 1) == 1.0
    h = -(0.75 * math.log(0.75) + 0.25 * math.log(0.25))
    assert evenness([0.75, 0.25], 2) == pytest.approx(h / math.log(2))  # 0.811278...
    assert evenness([0.75, 0.25, 0.0], 3) == pytest.approx(h / math.log(3))  # ln K_seen, not ln 2
    assert min_share_ratio([0.75, 0.25], 2) == 0.5
    assert min_share_ratio([0.5, 0.5], 2) == 1.0
    with pytest.raises(ValueError, match="k_seen"):
        evenness([0.5, 0.5], 3)



@pytest.mark.parametrize("fn", [evenness, min_share_ratio])
@pytest.mark.parametrize("shares", [[30, 10], [50.0, 50.0], [0.5, 0.25]], ids=["counts", "percent", "part"])
def test_evenness_and_min_share_ratio_refuse_shares_that_do_not_sum_to_one(fn, shares):
    # Counts [30, 10] gave evenness -180.4 and a min-share ratio of 20; percentages -564.4 and 100.
    with pytest.raises(ValueError, match="sum to 1.*counts / counts.sum"):
        fn(shares, 2)
    assert fn(np.asarray(shares, dtype=np.float64) / np.sum(shares), 2) == fn(
        [s / sum(shares) for s in shares], 2)  # the fix the message names works

def evenness_comp() -> pd.DataFrame:
    rows = [
        ("hrb", 0, 0, "long", False, 0, 0),  # snapshot at step 0: nothing seen -> skipped
        ("hrb", 0, 100, "fifo", True, 0, 10),
        ("hrb", 0, 100, "long", False, 0, 40),
        ("hrb", 0, 150, "fifo", True, 1, 10),
        ("hrb", 0, 150, "long", False, 0, 30),
        ("hrb", 0, 150, "long", False, 1, 10),
    ]
    return pd.DataFrame(rows, columns=["buffer", "seed", "step", "part", "is_fifo", "task", "count"])


def test_evenness_table_counts_tasks_seen_strictly_before_the_snapshot():
    table = evenness_table(evenness_comp(), [0, 100, 200])
    assert list(table.columns) == ["buffer", "seed", "step", "k_seen", "evenness", "min_share_ratio"]
    # Step 100 = the change point: task 1 (starting at 100) not yet seen.
    assert table["step"].tolist() == [100, 150]
    assert table["k_seen"].tolist() == [1, 2]
    assert table["evenness"].tolist() == pytest.approx([1.0, 0.8112781244591328])
    assert table["min_share_ratio"].tolist() == pytest.approx([1.0, 0.5])
    whole = evenness_table(evenness_comp(), [0, 100, 200], view="whole")
    assert whole["evenness"].tolist() == pytest.approx([1.0, 0.9709505944546686])  # shares 0.6 / 0.4
    assert whole["min_share_ratio"].tolist() == pytest.approx([1.0, 0.8])


def test_evenness_table_with_revisits_and_a_mismatched_schedule():
    revisit = evenness_table(evenness_comp(), [(0, 0), (100, 1), (120, 0), (140, 2)])
    assert revisit["k_seen"].tolist() == [1, 3]  # distinct tasks {0, 1, 2} before step 150
    assert revisit["min_share_ratio"].tolist() == pytest.approx([1.0, 0.0])
    with pytest.raises(ValueError, match="has not shown"):
        evenness_table(evenness_comp(), [0, 150, 200])  # snapshot 150 holds task 1, which starts at 150


@pytest.mark.parametrize(("change_points", "match"), [
    ([0, 100.5, 200], "segment 1's start must be whole numbers"),
    ([(0, 0), (100, 0.5)], "segment 1 must be whole numbers"),
    ([(0, 0), (100,)], "segment 1 must be a pair"),
])
def test_evenness_table_refuses_fractional_segment_starts_and_tasks(change_points, match):
    # int() truncated a start of 100.5 to 100 and a task of 0.5 to 0.
    with pytest.raises(ValueError, match=match):
        evenness_table(evenness_comp(), change_points)


# --------------------------------------------------------------------------------------------------
# Task-boundary detection
# --------------------------------------------------------------------------------------------------


def test_detection_scores_matching_rules():
    # Windows (W = 2000): g=1000 -> [1000, 3000); g=5000 -> [5000, 5500) (cut at the next g); g=5500 -> [5500, 7500).
    sc = detection_scores([9000, 1300, 900, 5600, 1200], [0, 1000, 5000, 5500], window=2000)
    # 900: before g -> FP; 1200: TP (latency 200); 1300: second in the same window -> FP; 5600: TP for 5500
    # (latency 100); 9000: beyond W -> FP; g=5000 is missed.
    assert (sc["tp"], sc["fp"], sc["n_detections"], sc["n_truth"]) == (2, 3, 5, 3)
    assert sc["precision"] == 0.4
    assert sc["recall"] == pytest.approx(2 / 3)
    assert sc["latencies"] == [200, 100]
    assert sc["mean_latency"] == 150.0


def test_detection_scores_edges():
    late = detection_scores([3500], [0, 1000], window=2000)
    assert (late["tp"], late["fp"], late["precision"], late["recall"]) == (0, 1, 0.0, 0.0)
    assert math.isnan(late["mean_latency"])
    # A detection exactly at g_{j+1} belongs to g_{j+1}, not g_j (half-open window).
    edge = detection_scores([1500], [0, 1000, 1500], window=2000)
    assert edge["latencies"] == [0] and edge["recall"] == 0.5
    none = detection_scores([], [0, 20_000, 120_000])
    assert math.isnan(none["precision"]) and none["recall"] == 0.0 and math.isnan(none["mean_latency"])
    assert detection_scores([20_000 + 9_999], [0, 20_000])["tp"] == 1  # default W = 10 000
    assert detection_scores([20_000 + 10_000], [0, 20_000])["tp"] == 0



def test_detection_scores_refuse_fractional_flat_or_boolean_steps():
    # 15 000.7 was truncated to 15 000 (a latency of 0), a (1, k) array was flattened, NaN a cast error.
    with pytest.raises(ValueError, match="detections must be whole numbers"):
        detection_scores([15_000.7], [0, 15_000])
    with pytest.raises(ValueError, match="detections must be whole numbers"):
        detection_scores([np.nan], [0, 15_000])
    with pytest.raises(ValueError, match="1-D"):
        detection_scores([[15_001, 15_002]], [0, 15_000])
    with pytest.raises(ValueError, match="not bools"):
        detection_scores([True], [0, 1])
    with pytest.raises(ValueError, match="integers"):
        detection_scores(np.array([True]), [0, 1])
    assert detection_scores(np.array([15_001.0]), [0, 15_000]) == detection_scores([15_001], [0, 15_000])

def test_detection_scores_and_table_refuse_fractional_change_points_and_front_capacity():
    # int() truncated a change point of 15 000.5 to 15 000 and a C_f of 50.9 to 50.
    with pytest.raises(ValueError, match="change_points must be whole numbers"):
        detection_scores([15_001], [0, 15_000.5])
    with pytest.raises(ValueError, match="change_points must be whole numbers"):
        detection_scores([15_001], [0, True])
    bounds = pd.DataFrame({"buffer": "hrbts", "seed": [0], "step": [1200]})
    with pytest.raises(ValueError, match="front_capacity must be an integer >= 0"):
        detection_table(bounds, [0, 1000], front_capacity=50.9)
    assert detection_scores([15_001], [0.0, 15_000.0]) == detection_scores([15_001], [0, 15_000])


def test_detection_table_lists_runs_without_detections():
    bounds = pd.DataFrame({"buffer": "hrbts", "seed": [0, 0], "offer_index": [1150, 5550], "step": [1200, 5600],
                           "env_time": [1250, 5650], "n_subreservoirs": [2, 3]})
    runs = pd.DataFrame({"buffer": ["hrbts", "hrbts"], "seed": [0, 1]})
    table = detection_table(bounds, [0, 1000, 5000, 5500], window=2000, front_capacity=50, runs=runs)
    assert table["seed"].tolist() == [0, 1]
    assert table["tp"].tolist() == [2, 0]
    assert table["precision"].iloc[0] == 1.0 and math.isnan(table["precision"].iloc[1])
    assert table["recall"].tolist() == pytest.approx([2 / 3, 0.0])
    assert table["mean_latency"].iloc[0] == 150.0
    assert table["mean_decision_latency"].iloc[0] == 200.0
    assert table["n_subreservoirs"].tolist() == [3, 1]
    empty = detection_table(pd.DataFrame(), [0, 1000], runs=runs)
    assert empty["n_detections"].tolist() == [0, 0] and empty["recall"].tolist() == [0.0, 0.0]
