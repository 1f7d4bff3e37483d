"""Figures (SPEC §5.2, §5.3): panel counts, one line per buffer with the right label and values, bands that are
the report's intervals, change-point and boundary lines where they belong, composition bars equal to
hand-computed mean shares and to the rows of the figure's CSV, and atomic PNG / PDF / JSON output. The
frames here are small synthetic tables shaped like the results store's; tests/test_views.py draws the
shipped runs."""

from __future__ import annotations

import json

import matplotlib as mpl
import numpy as np
import pandas as pd
import pytest
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from curiosity_paper import plots, verdicts, views
from curiosity_paper.labels import BUFFER_LABELS, ENV_LABELS, buffer_label, env_label
from curiosity_replay.algos.buffers import BUFFER_NAMES
from curiosity_replay.analysis import metrics, stats
from curiosity_replay.tasks.schedules import ENVS

KEY = {"run_id": "r", "env": "pendulum", "setting": "prolonged", "profile": "smoke"}
LABELS = ["l = 1.0", "l = 1.4", "l = 1.8"]
STEPS = [0, 1000, 2000, 3000]


def ret(buffer: str, seed: int, task: int, step: int, episode: int) -> float:
    """A deterministic return that differs by every key, so a wrong grouping changes the curve."""
    return {"fifo": -500.0, "hcb": -200.0}[buffer] + 37.0 * seed + 11.0 * task + 0.05 * step + 3.0 * episode


def eval_frame(buffers=("hcb", "fifo"), seeds=(0, 1), tasks=(0, 1, 2), steps=STEPS, episodes=(0, 1)) -> pd.DataFrame:
    rows = [dict(KEY, buffer=b, seed=s, step=t, eval_task=k, task_value=1.0 + 0.4 * k, episode=e,
                 **{"return": ret(b, s, k, t, e), "success": bool((s + e) % 2)})
            for b in buffers for s in seeds for k in tasks for t in steps for e in episodes]
    return pd.DataFrame(rows)


def buffer_lines(ax: Axes) -> dict[str, object]:
    return {ln.get_gid().split(":", 1)[1]: ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("buffer:")}


def vline_xs(ax: Axes, gid: str) -> list[float]:
    return sorted(float(ln.get_xdata()[0]) for ln in ax.get_lines() if ln.get_gid() == gid)


def legend_texts(fig: Figure) -> list[str]:
    assert len(fig.legends) == 1, "one shared legend"
    return [t.get_text() for t in fig.legends[0].get_texts()]


# ------------------------------------------------------------------------------------------- basics
def test_every_env_has_the_papers_display_name():
    assert set(ENV_LABELS) == set(ENVS)
    assert env_label("metaworld") == "Meta-World" and env_label("walker2d") == "Walker2d"


def test_buffer_names_order_and_fixed_distinct_colours():
    assert [buffer_label(b) for b in plots.order_buffers(BUFFER_NAMES[::-1])] == [
        "FIFO", "HRB", "MTR", "HRBTS", "HCB", "HCB-TS", "Oracle"]
    assert set(BUFFER_LABELS) == set(BUFFER_NAMES)  # every buffer the library builds has its display name
    assert buffer_label("zeta") == "ZETA"
    assert BUFFER_NAMES[:5] == ("fifo", "hrb", "mtr", "hrbts", "hcb")
    assert set(plots.BUFFER_COLORS) == set(BUFFER_NAMES)
    assert len(set(plots.BUFFER_COLORS.values())) == len(plots.BUFFER_COLORS)
    assert plots.order_buffers(["zeta", "hcb", "fifo", "mtr", "hcb"]) == ["fifo", "mtr", "hcb", "zeta"]
    assert plots.buffer_color("zeta") == plots.buffer_color("zeta")


def test_step_and_thousands_formatting():
    assert [plots.format_steps(v) for v in (0, 950, 2500, 50_000, 150_000, 1_200_000)] == [
        "0", "950", "2.5k", "50k", "150k", "1.2M"]
    assert plots.format_thousands(20_000) == "20\u2009000"
    assert plots.format_thousands(146_158) == "146\u2009158"


def test_rc_params_untouched_by_import_and_plotting():
    before = dict(mpl.rcParams)
    plots.plot_returns(views.return_curves(eval_frame()), task_labels=LABELS)
    plots.plot_schedules([{"t": [0, 10], "value": [1, 2], "title": "a", "ylabel": "l"}])
    after = dict(mpl.rcParams)
    assert {k for k in before if before[k] != after[k]} == set()


# ------------------------------------------------------------------------------------------- returns
def test_plot_returns_panels_lines_values_band_legend_and_change_points():
    df = eval_frame()
    fig = plots.plot_returns(views.return_curves(df), task_labels=LABELS, change_points=(0, 1500, 2500),
                             title="Fig. 12")
    assert len(fig.axes) == 3
    assert [ax.get_title() for ax in fig.axes] == LABELS
    assert fig.axes[0].get_ylabel() == "Evaluation reward"
    assert all(ax.get_xlabel() == "Environment steps" for ax in fig.axes)
    assert legend_texts(fig) == ["FIFO", "HCB"]  # BUFFER_NAMES's order, not frame order
    for k, ax in enumerate(fig.axes):
        lines = buffer_lines(ax)
        assert sorted(lines) == ["fifo", "hcb"]
        for b, ln in lines.items():
            assert ln.get_label() == buffer_label(b)
            assert ln.get_color() == plots.BUFFER_COLORS[b]
            np.testing.assert_array_equal(ln.get_xdata(), STEPS)
            # mean over seeds of (mean over the two episodes)
            want = [np.mean([np.mean([ret(b, s, k, t, e) for e in (0, 1)]) for s in (0, 1)]) for t in STEPS]
            np.testing.assert_allclose(ln.get_ydata(), want)
        assert vline_xs(ax, "change_point") == [1500.0, 2500.0]  # 0 is not drawn
        bands = [c for c in ax.collections if (c.get_gid() or "").startswith("band:")]
        assert len(bands) == 2
    assert fig.get_suptitle() == "Fig. 12"


def band_edges(ax: Axes, buffer: str, steps) -> tuple[list[float], list[float]]:
    """(low, high) of the drawn band of ``buffer`` at each step, read from the polygon's vertices."""
    (band,) = [c for c in ax.collections if c.get_gid() == f"band:{buffer}"]
    verts = band.get_paths()[0].vertices
    ys = [verts[verts[:, 0] == t, 1] for t in steps]
    return [float(min(y)) for y in ys], [float(max(y)) for y in ys]


@pytest.mark.parametrize("seeds", [(0, 1, 2, 5), tuple(range(9))])
def test_the_figures_band_is_the_reports_interval_for_the_same_seeds(seeds):
    """One bootstrap: at every step the band equals verdicts.ci of the seeds' per-evaluation means, exactly,
    with the report's resample count and seed, and the figure's CSV holds the band it draws."""
    df = eval_frame(buffers=("hcb",), seeds=seeds, tasks=(0,))
    rng = np.random.default_rng(1)
    df["return"] = df["return"] + rng.normal(0, 30, len(df))
    curves = views.return_curves(df)
    fig = plots.plot_returns(curves, task_labels=LABELS)
    ax = fig.axes[0]
    low, high = band_edges(ax, "hcb", STEPS)
    at_step = curves.drop_duplicates("step").set_index("step")
    assert (low, high) == (at_step["band_low"].tolist(), at_step["band_high"].tolist())
    per_eval = df.groupby(["seed", "step"])["return"].mean().unstack("step")
    for i, t in enumerate(STEPS):
        m, lo, hi = verdicts.ci(per_eval[t].to_numpy())
        assert (low[i], high[i]) == (lo, hi)
        assert buffer_lines(ax)["hcb"].get_ydata()[i] == m
        assert (m, lo, hi) == stats.bootstrap_mean_ci(per_eval[t].to_numpy(), reps=stats.N_RESAMPLES, seed=0)


def test_a_step_some_seeds_lack_gets_the_interval_of_the_seeds_that_have_it():
    df = eval_frame(buffers=("hcb",), seeds=(0, 1, 2), tasks=(0,))
    df = df[~((df["seed"] == 2) & (df["step"] == 3000))]  # seed 2 stopped before its last evaluation
    ax = plots.plot_returns(views.return_curves(df), task_labels=LABELS).axes[0]
    low, high = band_edges(ax, "hcb", [3000])
    per_eval = df.groupby(["seed", "step"])["return"].mean().unstack("step")
    assert (low[0], high[0]) == verdicts.ci(per_eval[3000].dropna().to_numpy())[1:]


def test_plot_returns_panel_subset_extra_lines_no_band_and_success():
    df = eval_frame()
    extra = {2: [(500, "green"), (900, "red")], 0: [(100, "green")]}
    fig = plots.plot_returns(views.return_curves(df), task_labels=LABELS, panels=[2], extra_lines=extra, band=False)
    (ax,) = fig.axes
    assert ax.get_title() == "l = 1.8"
    assert vline_xs(ax, "extra:green") == [500.0] and vline_xs(ax, "extra:red") == [900.0]
    assert not [c for c in ax.collections if (c.get_gid() or "").startswith("band:")]
    fig = plots.plot_returns(views.return_curves(df, value="success"), task_labels=LABELS, value="success")
    assert fig.axes[0].get_ylabel() == "Success rate"
    # success = (seed + episode) odd: mean over 2 episodes = 0.5 for every seed
    np.testing.assert_allclose(buffer_lines(fig.axes[0])["fifo"].get_ydata(), 0.5)


def test_curves_refuse_mixed_experiments_and_the_plots_refuse_the_eval_table():
    df = eval_frame()
    df.loc[df.index[:5], "env"] = "hopper"
    with pytest.raises(ValueError, match="env"):
        views.return_curves(df)
    with pytest.raises(ValueError, match="env"):
        views.task_average_curves(df)
    with pytest.raises(ValueError, match="return_curves"):
        plots.plot_returns(eval_frame(), task_labels=LABELS)
    with pytest.raises(ValueError, match="task_average_curves"):
        plots.plot_task_average(eval_frame(), schedule_t=[0], schedule_value=[1.0], value_label="l")


def test_plot_task_average_mean_over_tasks_and_schedule_axis():
    df = eval_frame()
    t = np.array([0, 1000, 2000, 3000])
    v = np.array([1.0, 1.4, 1.8, 1.4])
    curves = views.task_average_curves(df)
    fig = plots.plot_task_average(curves, schedule_t=t, schedule_value=v, value_label="Pendulum length l")
    assert len(fig.axes) == 2
    main, twin = fig.axes
    assert twin.get_ylabel() == "Pendulum length l"
    (sched,) = [ln for ln in twin.get_lines() if ln.get_gid() == "schedule"]
    np.testing.assert_array_equal(sched.get_xdata(), t)
    np.testing.assert_array_equal(sched.get_ydata(), v)
    lines = buffer_lines(main)
    for b in ("fifo", "hcb"):
        want = [np.mean([ret(b, s, k, step, e) for s in (0, 1) for k in (0, 1, 2) for e in (0, 1)]) for step in STEPS]
        np.testing.assert_allclose(lines[b].get_ydata(), want)
        low, high = band_edges(main, b, STEPS)
        at_step = curves[curves["buffer"] == b].drop_duplicates("step").set_index("step")
        assert (low, high) == (at_step["band_low"].tolist(), at_step["band_high"].tolist())
    assert legend_texts(fig) == ["FIFO", "HCB", "Pendulum length l"]


# ------------------------------------------------------------------------------------------- composition
def comp_frame(fifo_flag: bool = False) -> pd.DataFrame:
    """FIFO (one part) and HRB (front 'fifo' + 'reservoir'), seeds 0 / 1, snapshots 1000 / 2000."""
    rows = []

    def add(buffer, seed, step, part, is_fifo, counts):
        for task, count in counts.items():
            rows.append(dict(KEY, buffer=buffer, seed=seed, step=step, part=part, is_fifo=is_fifo, task=task,
                             count=count, mean_step=step / 2, mean_cur=0.1))

    add("fifo", 0, 1000, "fifo", fifo_flag, {0: 60, 1: 40})
    add("fifo", 1, 1000, "fifo", fifo_flag, {0: 80, 1: 20})
    add("fifo", 0, 2000, "fifo", fifo_flag, {2: 100})
    add("fifo", 1, 2000, "fifo", fifo_flag, {1: 10, 2: 90})
    add("hrb", 0, 1000, "fifo", True, {1: 10})
    add("hrb", 0, 1000, "reservoir", False, {0: 50, 1: 40})
    add("hrb", 1, 1000, "fifo", True, {1: 10})
    add("hrb", 1, 1000, "reservoir", False, {0: 70, 1: 20})
    add("hrb", 0, 2000, "fifo", True, {2: 10})
    add("hrb", 0, 2000, "reservoir", False, {0: 30, 1: 30, 2: 30})
    add("hrb", 1, 2000, "fifo", True, {2: 10})
    add("hrb", 1, 2000, "reservoir", False, {0: 45, 1: 45})
    return pd.DataFrame(rows)


def bar_heights(ax: Axes) -> np.ndarray:
    """tasks × buffers heights of the stacked bars."""
    return np.array([[p.get_height() for p in cont] for cont in ax.containers])


NON_FIFO = {  # hand-computed mean shares over the two seeds: [task0, task1, task2] per buffer
    1000: {"fifo": [0.7, 0.3, 0.0], "hrb": [(50 / 90 + 70 / 90) / 2, (40 / 90 + 20 / 90) / 2, 0.0]},
    2000: {"fifo": [0.0, 0.05, 0.95], "hrb": [(1 / 3 + 0.5) / 2, (1 / 3 + 0.5) / 2, 1 / 6]},
}
WHOLE_HRB = {1000: [(50 + 70) / 200, (50 + 30) / 200, 0.0], 2000: [(30 + 45) / 200, (30 + 45) / 200, 0.25]}


def shares_of(comp: pd.DataFrame, view: str = "non_fifo") -> pd.DataFrame:
    """metrics.composition_shares of one view over tasks 0-2 (as the notebook calls it)."""
    return metrics.composition_shares(comp, view=view, tasks=[0, 1, 2])


def drawn(comp: pd.DataFrame, times, view: str = "non_fifo", tolerance: float = 0, **kw) -> Figure:
    """The composition figure of ``times`` from the view the notebook draws and writes."""
    snaps = views.composition_snapshots(shares_of(comp, view), times, tolerance)
    return plots.plot_composition(snaps, snapshot_times=times, task_labels=LABELS, view=view, **kw)


@pytest.mark.parametrize("fifo_flag", [False, True])
def test_composition_shares_fifo_only_buffer_uses_whole_buffer_hybrid_excludes_front(fifo_flag):
    shares = shares_of(comp_frame(fifo_flag))
    np.testing.assert_allclose(shares.groupby(["buffer", "seed", "step"])["share"].sum(), 1.0)
    got = shares.groupby(["step", "buffer", "task"])["share"].mean()
    for step, per_buf in NON_FIFO.items():
        for b, want in per_buf.items():
            np.testing.assert_allclose([got[(step, b, k)] for k in range(3)], want)


@pytest.mark.parametrize("fifo_flag", [False, True])
def test_plot_composition_bar_heights_are_mean_non_fifo_shares(fifo_flag):
    fig = drawn(comp_frame(fifo_flag), [1000, 2000])
    assert len(fig.axes) == 2
    assert [ax.get_title() for ax in fig.axes] == ["s = 1\u2009000", "s = 2\u2009000"]
    assert fig.axes[0].get_ylabel() == "Share of buffer"
    assert legend_texts(fig) == LABELS
    for ax, step in zip(fig.axes, (1000, 2000)):
        assert [t.get_text() for t in ax.get_xticklabels()] == ["FIFO", "HRB"]
        assert ax.get_ylim() == (0.0, 1.0)
        h = bar_heights(ax)
        np.testing.assert_allclose(h[:, 0], NON_FIFO[step]["fifo"])
        np.testing.assert_allclose(h[:, 1], NON_FIFO[step]["hrb"])
        # segments are stacked: each starts where the previous ended
        for j in range(2):
            bottoms = [cont[j].get_y() for cont in ax.containers]
            np.testing.assert_allclose(bottoms, np.concatenate([[0.0], np.cumsum(h[:-1, j])]))


def test_plot_composition_whole_view_buffer_selection_and_missing_snapshot():
    fig = drawn(comp_frame(), [1000, 2000, 2500], "whole", buffers=["hrb"])
    assert len(fig.axes) == 3
    assert fig.axes[0].get_ylabel() == "Share of buffer (whole)"
    for ax, step in zip(fig.axes[:2], (1000, 2000)):
        assert [t.get_text() for t in ax.get_xticklabels()] == ["HRB"]
        np.testing.assert_allclose(bar_heights(ax)[:, 0], WHOLE_HRB[step])
    np.testing.assert_allclose(bar_heights(fig.axes[2]), 0.0)  # no snapshot at 2500
    assert all(not ax.texts for ax in fig.axes)  # an empty panel is not a missing run
    unrun = drawn(comp_frame(), [1000], buffers=["fifo", "hrb", "hcb"])
    assert [(t.get_text(), t.get_position()[0]) for t in unrun.axes[0].texts] == [("no run", 2)]
    near = drawn(comp_frame(), [1999], tolerance=1)
    np.testing.assert_allclose(bar_heights(near.axes[0])[:, 1], NON_FIFO[2000]["hrb"])
    rows = views.composition_snapshots(shares_of(comp_frame()), [1999], tolerance=1)
    assert rows["step"].unique().tolist() == [2000] and rows["time"].unique().tolist() == [1999]


def with_empty_views() -> pd.DataFrame:
    """comp_frame plus a snapshot at 500 where HRB's long-term part is empty on seed 0 (only its front holds
    data) but not on seed 1, and a snapshot at 300 where it is empty on both seeds."""
    extra = []
    for seed, step, part, is_fifo, counts in [(0, 500, "fifo", True, {0: 10}), (1, 500, "fifo", True, {0: 10}),
                                              (1, 500, "reservoir", False, {0: 3, 1: 1}),
                                              (0, 300, "fifo", True, {0: 10}), (1, 300, "fifo", True, {0: 10})]:
        for task, count in counts.items():
            extra.append(dict(KEY, buffer="hrb", seed=seed, step=step, part=part, is_fifo=is_fifo, task=task,
                              count=count, mean_step=step / 2, mean_cur=0.1))
    for seed in (0, 1):
        for step in (300, 500):
            extra.append(dict(KEY, buffer="fifo", seed=seed, step=step, part="fifo", is_fifo=False, task=0,
                              count=step, mean_step=step / 2, mean_cur=0.1))
    return pd.concat([comp_frame(), pd.DataFrame(extra)], ignore_index=True)


def test_an_empty_view_is_nan_in_the_csv_and_left_out_of_the_bar():
    """SPEC §5.2: a seed whose view holds nothing has share NaN (count 0) and no say in the mean; a bar no
    seed has data for is empty."""
    rows = views.composition_snapshots(shares_of(with_empty_views()), [300, 500])
    hrb0 = rows[(rows.buffer == "hrb") & (rows.seed == 0)]
    assert len(hrb0) == 6 and hrb0["share"].isna().all() and (hrb0["count"] == 0).all()
    fig = drawn(with_empty_views(), [300, 500])
    np.testing.assert_array_equal(bar_heights(fig.axes[0])[:, 1], 0.0)  # no seed: no bar
    np.testing.assert_allclose(bar_heights(fig.axes[1])[:, 1], [0.75, 0.25, 0.0])  # seed 1 alone


@pytest.mark.parametrize("times, tolerance", [([300, 500, 1000, 2000], 0), ([499, 1999], 1)])
def test_plotted_bars_equal_the_rows_of_the_figures_csv(times, tolerance):
    """One computed value: the notebook's CSV holds views.composition_snapshots, whose mean_share is every
    bar (the mean over seeds of the rows' shares, NaN rows left out), and every row has its bar."""
    shares = shares_of(with_empty_views())
    csv = views.composition_snapshots(shares, times, tolerance)
    fig = plots.plot_composition(csv, snapshot_times=times, task_labels=LABELS)
    names = plots.order_buffers(shares["buffer"].unique())
    for ax, time in zip(fig.axes, times):
        step = min(set(shares["step"]), key=lambda s: (abs(s - time), -s))
        at = csv[csv["time"] == time]
        assert set(at["step"]) == {step}
        want = at.groupby(["task", "buffer"])["share"].mean().unstack("buffer").reindex(columns=names).fillna(0.0)
        drawn_share = at.groupby(["task", "buffer"])["mean_share"].first().unstack("buffer")
        drawn_share = drawn_share.reindex(columns=names).fillna(0.0)
        # atol: matplotlib keeps a stacked segment as its two edges, so its height is a difference of sums
        np.testing.assert_allclose(bar_heights(ax), want.to_numpy(), rtol=0, atol=1e-12)
        np.testing.assert_allclose(bar_heights(ax), drawn_share.to_numpy(), rtol=0, atol=1e-12)
    assert set(csv.columns) == {*shares.columns, "time", "mean_share"}
    assert csv.index.is_monotonic_increasing  # the rows of shares, in its order


def test_plot_composition_wants_the_snapshots_not_the_composition_table():
    with pytest.raises(ValueError, match="composition_shares"):
        views.composition_snapshots(comp_frame(), [1000])
    with pytest.raises(ValueError, match="composition_snapshots"):
        plots.plot_composition(shares_of(comp_frame()), snapshot_times=[1000], task_labels=LABELS)
    with pytest.raises(ValueError, match="view"):
        drawn(comp_frame(), [1000], view="front")


# ------------------------------------------------------------------------------------------- detector
def detector_frame(n: int = 300, cand_at=(range(104, 112), range(204, 210)), bounds=(104, 204)) -> pd.DataFrame:
    idx = np.arange(n)
    cand = np.zeros(n, bool)
    for r in cand_at:
        cand[list(r)] = True
    value = 1.0 + 0.1 * np.sin(idx / 7.0)
    mean = pd.Series(value).rolling(10).mean().to_numpy()
    return pd.DataFrame({"index": idx, "value": value, "mean": mean, "std": 0.1, "snr": mean / 0.1,
                         "candidate": cand, "quiet_count": 0, "boundary": np.isin(idx, bounds), "step": idx + 5,
                         "env_time": idx + 15})


def test_plot_detector_trace_panels_lines_and_secondary_axis():
    det = detector_frame()
    bdf = pd.DataFrame({"offer_index": [104, 204], "step": [109, 209], "env_time": [119, 219],
                        "n_subreservoirs": [2, 3]})
    fig = plots.plot_detector_trace(det, boundaries_df=bdf, change_points=(0, 100, 200), front_capacity=10,
                                    threshold=4.5, title="Fig. 2")
    assert len(fig.axes) == 3
    for ax in fig.axes:
        assert vline_xs(ax, "boundary") == [104.0, 204.0]
        assert vline_xs(ax, "change_point") == [100.0, 200.0]  # offer k is the transition of env step k
    top, mid, bot = fig.axes
    assert {ln.get_gid() for ln in top.get_lines()} >= {"value", "mean"}
    (thr,) = [ln for ln in mid.get_lines() if ln.get_gid() == "threshold"]
    assert list(thr.get_ydata()) == [4.5, 4.5]
    (cand,) = [ln for ln in bot.get_lines() if ln.get_gid() == "candidate"]
    np.testing.assert_array_equal(cand.get_ydata(), det["candidate"].astype(float))
    secs = [c for c in top.child_axes if type(c).__name__ == "SecondaryAxis"]
    assert len(secs) == 1
    FigureCanvasAgg(fig).draw()
    lo, hi = top.get_xlim()
    assert secs[0].get_xlim() == pytest.approx((lo + 10, hi + 10))
    assert "Env time" in secs[0].get_xlabel()


def test_plot_detector_trace_uses_boundary_flags_without_table():
    fig = plots.plot_detector_trace(detector_frame(bounds=(150,)))
    assert vline_xs(fig.axes[1], "boundary") == [150.0]
    assert vline_xs(fig.axes[1], "change_point") == []


def test_plot_detector_trace_downsamples_long_traces_but_keeps_candidates_and_boundaries():
    n = 150_000
    cand_at = (range(20_001, 20_050), range(120_003, 120_007), [77_777])
    det = detector_frame(n, cand_at=cand_at, bounds=(20_001, 120_003))
    fig = plots.plot_detector_trace(det, change_points=(20_000, 120_000), front_capacity=1000)
    top, _, bot = fig.axes
    (value,) = [ln for ln in top.get_lines() if ln.get_gid() == "value"]
    assert len(value.get_xdata()) < 21_000
    (cand,) = [ln for ln in bot.get_lines() if ln.get_gid() == "candidate"]
    xs, ys = np.asarray(cand.get_xdata()), np.asarray(cand.get_ydata())
    want = np.flatnonzero(det["candidate"].to_numpy())
    np.testing.assert_array_equal(np.sort(xs[ys == 1.0]), want)
    # the points just before and after each run of candidates are kept too, so the step plot is exact
    assert {20_000, 20_050, 120_002, 120_007, 77_776, 77_778} <= set(xs.astype(int))
    assert vline_xs(bot, "boundary") == [20_001.0, 120_003.0]
    assert vline_xs(bot, "change_point") == [20_000.0, 120_000.0]
    mask = plots.downsample_mask(100, max_points=1000)
    assert mask.all()


# ------------------------------------------------------------------------------------------- schedules
def test_plot_schedules_and_change_point_fractions():
    panels = [{"t": [0, 20_000, 120_000, 150_000], "value": [1.0, 1.4, 1.8, 1.8], "title": "(a) prolonged",
               "ylabel": "l", "vlines": [81_694, 110_977]},
              {"t": np.arange(0, 1000, 10), "value": np.sin(np.arange(0, 1000, 10) / 100), "title": "(c) sine",
               "ylabel": "l"}]
    fig = plots.plot_schedules(panels)
    assert len(fig.axes) == 2
    assert [ax.get_title() for ax in fig.axes] == ["(a) prolonged", "(c) sine"]
    assert vline_xs(fig.axes[0], "vline") == [81_694.0, 110_977.0]
    assert vline_xs(fig.axes[1], "vline") == []
    (sched,) = [ln for ln in fig.axes[0].get_lines() if ln.get_gid() == "schedule"]
    assert sched.get_drawstyle() == "steps-post"
    np.testing.assert_array_equal(sched.get_ydata(), [1.0, 1.4, 1.8, 1.8])

    rows = [("Pendulum", [13.3, 80.0]), ("Hopper", [12.5, 87.5]), ("Walker2d", [62.5, 87.5]),
            ("Meta-World", [25.0, 75.0])]
    fig = plots.plot_change_point_fractions(rows)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_yticklabels()] == ["Pendulum", "Hopper", "Walker2d", "Meta-World"]
    marks = [ln for ln in ax.get_lines() if ln.get_gid() == "change_point"]
    assert [list(m.get_xdata()) for m in marks] == [r[1] for r in rows]
    assert [list(m.get_ydata()) for m in marks] == [[i, i] for i in range(4)]
    assert "13.3 %" in [t.get_text() for t in ax.texts]


# ------------------------------------------------------------------------------------------- saving
def test_save_figure_writes_png_pdf_json_atomically(tmp_path):
    fig = plots.plot_returns(views.return_curves(eval_frame()), task_labels=LABELS, change_points=(1500,),
                             title="Fig. 12")
    out = tmp_path / "figs" / "nested"
    sidecar = {"figure": "fig12", "runs": ["a", "b"], "path": tmp_path}
    paths = plots.save_figure(fig, out, "fig12_pendulum", sidecar)
    assert set(paths) == {"png", "pdf", "json"}
    assert paths["png"] == out / "fig12_pendulum.png"
    assert paths["png"].read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert paths["pdf"].read_bytes()[:5] == b"%PDF-"
    assert all(p.stat().st_size > 0 for p in paths.values())
    text = paths["json"].read_text()
    meta = json.loads(text)
    assert meta["figure"] == "fig12" and meta["runs"] == ["a", "b"] and meta["path"] == str(tmp_path)
    assert [a["title"] for a in meta["axes"]] == LABELS
    assert meta["axes"][0]["ylabel"] == "Evaluation reward"
    assert meta["suptitle"] == "Fig. 12"
    assert text == json.dumps(meta, sort_keys=True, indent=2) + "\n"
    assert sorted(p.name for p in out.iterdir()) == ["fig12_pendulum.json", "fig12_pendulum.pdf",
                                                    "fig12_pendulum.png"]  # no temporary files left
    assert fig.axes == []  # closed
    with pytest.raises(ValueError):
        plots.save_figure(plots.plot_schedules([{"t": [0, 1], "value": [0, 1]}]), out, "x", {"axes": 1})
