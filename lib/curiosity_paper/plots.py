"""Figures of the paper from the tidy tables of the results store (SPEC §5.2, §5.3).

Every function draws numbers computed before it is called and returns a :class:`matplotlib.figure.Figure`;
nothing is computed for the figure alone, shown, or left in global state. A curve figure draws the frame of
:func:`curiosity_paper.views.return_curves` or :func:`~curiosity_paper.views.task_average_curves` (each
seed's curve with the mean over seeds and its band beside it, :func:`curiosity_replay.analysis.metrics.curve_bands`),
a composition figure the rows of :func:`curiosity_paper.views.composition_snapshots`; the notebook writes
the figure's CSV from the same frame. Figures are built
with :class:`~matplotlib.figure.Figure` directly (no pyplot figure manager), inside a ``seaborn``
``whitegrid`` :func:`matplotlib.rc_context`, so importing this module or calling a function leaves
``matplotlib.rcParams`` as it was. :func:`save_figure` writes PNG, PDF and a JSON sidecar atomically.

Map from paper figure to function (SPEC §5.3):

==========================  =======================================================================
Fig. 2                      :func:`plot_detector_trace`
Figs. 5, 6, 8               :func:`plot_schedules`
Fig. 7                      :func:`plot_change_point_fractions`
Figs. 10, 11, 15, 16,       :func:`plot_composition` (rows of
18, 19                      :func:`curiosity_paper.views.composition_snapshots`)
Figs. 12, 13, 14, 17,       :func:`plot_returns` (frame of :func:`curiosity_paper.views.return_curves`;
20, 21, 22, 24              ``extra_lines`` for Figs. 20 / 21's burst lines)
Figs. 23, 25                :func:`plot_task_average` (:func:`curiosity_paper.views.task_average_curves`)
==========================  =======================================================================

Aggregation (SPEC §5.2), done by the views: curves are the mean over seeds of the per-evaluation mean
return (mean over the evaluation episodes of one seed at one step), with a 95 % percentile-bootstrap band
over seeds (:func:`curiosity_replay.analysis.stats.bootstrap_mean_bands`: at every step, the interval the
report computes with :func:`~curiosity_replay.analysis.stats.bootstrap_mean_ci`, same resamples and seed);
composition bars are the mean share over seeds at the snapshot time of the shares of
:func:`curiosity_replay.analysis.metrics.composition_shares`, by default of the non-FIFO part.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib as mpl
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch
from matplotlib.ticker import FuncFormatter

from curiosity_paper.labels import buffer_label
from curiosity_replay.algos.buffers import BUFFER_NAMES
from curiosity_replay.analysis.metrics import BAND_COLUMNS
from curiosity_replay.experiments.results import atomic_write_bytes

# ------------------------------------------------------------------------------------------- buffers

#: One fixed colour per buffer, the same in every figure. Pure green, red and black are avoided because
#: they mark detected boundaries / burst starts, burst ends and change points (Figs. 2, 20, 21).
BUFFER_COLORS: dict[str, str] = {
    "fifo": "#4C72B0",    # blue
    "hrb": "#DD8452",     # orange
    "mtr": "#8172B3",     # purple
    "hrbts": "#937860",   # brown
    "hcb": "#00A6A6",     # teal
    "hcb_ts": "#DA8BC3",  # pink
    "oracle": "#8C8C8C",  # grey
}
_FALLBACK_COLORS = ("#CCB974", "#64B5CD", "#4D4D4D", "#B07AA1", "#9C755F")

BOUNDARY_COLOR = "#2CA02C"   # detected boundary (Fig. 2) / burst start (Fig. 20)
BURST_END_COLOR = "#D62728"  # burst end (Fig. 20)
CHANGE_POINT_COLOR = "black"
STEP_LABEL = "Environment steps"
RETURN_LABEL = "Evaluation reward"
SHARE_LABEL = "Share of buffer"
THIN_SPACE = "\u2009"


def buffer_color(name: str) -> str:
    """The fixed colour of a buffer (:data:`BUFFER_COLORS`); unknown ids get a stable fallback colour."""
    if name in BUFFER_COLORS:
        return BUFFER_COLORS[name]
    return _FALLBACK_COLORS[sum(map(ord, name)) % len(_FALLBACK_COLORS)]


def order_buffers(names: Iterable[str]) -> list[str]:
    """Unique buffer ids in the order of :data:`~curiosity_replay.algos.buffers.BUFFER_NAMES` (the paper's five,
    then the variants: the display order of every legend and bar chart), unknown ones after them in
    alphabetical order."""
    unique = set(names)
    known = [b for b in BUFFER_NAMES if b in unique]
    return known + sorted(unique - set(BUFFER_NAMES))


# ------------------------------------------------------------------------------------------- style
def _rc() -> dict[str, Any]:
    """rcParams of every figure: seaborn ``whitegrid`` plus readable (>= 9 pt) fonts."""
    rc: dict[str, Any] = dict(sns.axes_style("whitegrid"))
    rc.update({"font.size": 10, "axes.titlesize": 10, "axes.labelsize": 10, "xtick.labelsize": 9,
               "ytick.labelsize": 9, "legend.fontsize": 9, "legend.title_fontsize": 9, "figure.titlesize": 11,
               "lines.linewidth": 1.5, "axes.linewidth": 0.8})
    return rc


def _style() -> contextlib.AbstractContextManager[Any]:
    """Context manager applying :func:`_rc` for the duration of one figure's construction."""
    return mpl.rc_context(_rc())  # type: ignore[arg-type]  # stubs want Literal rc keys


def _figure(ncols: int, nrows: int = 1, *, width: float = 4.0, height: float = 3.0, sharex: bool = False,
            sharey: bool = False) -> tuple[Figure, np.ndarray]:
    """A constrained-layout figure of ``nrows × ncols`` panels, ``width`` inches per panel column."""
    fig = Figure(figsize=(max(width * ncols, 3.0), height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, sharex=sharex, sharey=sharey, squeeze=False)
    return fig, axes


def format_steps(x: float, _pos: object = None) -> str:
    """Tick label of an env-step axis: ``950``, ``50k``, ``2.5k``, ``1.2M``."""
    ax_ = abs(x)
    if ax_ >= 1e6:
        return f"{x / 1e6:.3g}M"
    if ax_ >= 1e3:
        return f"{x / 1e3:.4g}k"
    return f"{x:.4g}"


def _step_axis(ax: Axes, which: str = "x") -> None:
    fmt = FuncFormatter(format_steps)
    (ax.xaxis if which == "x" else ax.yaxis).set_major_formatter(fmt)


def format_thousands(value: float) -> str:
    """``20000`` -> ``"20 000"`` with a thin space as thousands separator (panel titles "s = 20 000")."""
    return f"{int(round(value)):,}".replace(",", THIN_SPACE)


def _require(frame: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what}: missing columns {missing}")


# ------------------------------------------------------------------------------------------- curves
#: Columns a curve figure reads: the line's keys and the mean over seeds with its band
#: (:data:`curiosity_replay.analysis.metrics.BAND_COLUMNS`).
CURVE_COLUMNS = ("buffer", "seed", "step", *BAND_COLUMNS)


def _check_curves(curves: pd.DataFrame, keys: Sequence[str], what: str) -> None:
    missing = [c for c in (*keys, *CURVE_COLUMNS) if c not in curves.columns]
    if missing:
        raise ValueError(f"{what}: curves lack columns {missing}; pass the frame of "
                         "curiosity_paper.views.return_curves or task_average_curves (the figure's CSV), "
                         "not the eval table itself")


def _draw_curve(ax: Axes, rows: pd.DataFrame, buffer: str, band: bool, **kw: Any) -> Line2D:
    """One line of :func:`~curiosity_replay.analysis.metrics.curve_bands` rows: the mean over seeds per step
    and, where more than one seed makes the line, its 95 % bootstrap band (SPEC §5.2), as computed there."""
    per_step = rows.drop_duplicates("step").sort_values("step", kind="stable")
    steps = per_step["step"].to_numpy(dtype=float)
    color = buffer_color(buffer)
    (line,) = ax.plot(steps, per_step["mean_over_seeds"].to_numpy(dtype=float), color=color,
                      label=buffer_label(buffer), gid=f"buffer:{buffer}", **kw)
    if band and rows["seed"].nunique() > 1:
        poly = ax.fill_between(steps, per_step["band_low"].to_numpy(dtype=float),
                               per_step["band_high"].to_numpy(dtype=float), color=color, alpha=0.2, linewidth=0)
        poly.set_gid(f"band:{buffer}")
    return line


def _group(key: Any) -> tuple[Any, ...]:
    """A ``groupby`` key as a tuple, whether pandas gives it as a scalar or a tuple."""
    return tuple(int(k) if isinstance(k, np.integer) else k for k in (key if isinstance(key, tuple) else (key,)))


def _vline(ax: Axes, x: float, *, color: str, gid: str, ls: str = "-", lw: float = 1.0, alpha: float = 1.0) -> None:
    ax.axvline(x, color=color, linestyle=ls, linewidth=lw, alpha=alpha, gid=gid, zorder=1.5)


def _shared_legend(fig: Figure, handles: Sequence[Any], labels: Sequence[str], *, title: str | None = None,
                   ncol: int | None = None) -> None:
    if handles:
        # About 1.2 in per entry, so a legend never runs past the figure's edges.
        ncol = ncol or min(len(labels), max(2, int(fig.get_figwidth() // 1.2)))
        fig.legend(handles, labels, loc="outside lower center", ncol=ncol, title=title, frameon=False)


# ------------------------------------------------------------------------------------------- returns
def plot_returns(curves: pd.DataFrame, *, task_labels: Sequence[str], change_points: Iterable[float] = (),
                 panels: Sequence[int] | None = None, title: str | None = None,
                 extra_lines: Mapping[int, Sequence[tuple[float, str]]] | None = None, band: bool = True,
                 value: str = "return", ylabel: str | None = None) -> Figure:
    """Evaluation reward vs env steps, one panel per test task (Figs. 12, 13, 14, 17, 20, 21, 22, 24).

    Args:
        curves: :func:`curiosity_paper.views.return_curves` of one experiment (the figure's CSV): per buffer,
            seed, ``eval_task`` and step, the mean over seeds and its band.
        task_labels: label of test task ``k`` (0-based ``eval_task``), e.g. ``["l = 1.0", "l = 1.4", ...]``.
        change_points: drawn as solid black vertical lines; a change point at 0 is skipped.
        panels: the 0-based ``eval_task`` ids to show, in this order (default: every task in the frame);
            ``[0]`` gives Fig. 22's single panel.
        title: figure suptitle.
        extra_lines: ``{eval_task: [(x, colour), ...]}`` extra vertical lines of that task's panel, for
            the green (burst start) / red (burst end) lines of Figs. 20 / 21.
        band: shade the 95 % bootstrap band over seeds (SPEC §5.2; the paper shows means only).
        value: the column the curves average, for the y label (``"success"``: the success rate of Fig. 14).
        ylabel: y label (default "Evaluation reward", or "Success rate" for ``value="success"``).

    Each panel has one line per buffer (gid ``buffer:<id>``): the ``mean_over_seeds`` column, with the
    ``band_low`` / ``band_high`` band (gid ``band:<id>``). One legend for the whole figure, buffers in
    :data:`~curiosity_replay.algos.buffers.BUFFER_NAMES`.
    """
    _check_curves(curves, ("eval_task",), "plot_returns")
    tasks = list(panels) if panels is not None else sorted(int(t) for t in curves["eval_task"].unique())
    if not tasks:
        raise ValueError("plot_returns: no test task to plot")
    buffers = order_buffers(curves["buffer"].unique())
    lines = {_group(k): rows for k, rows in curves.groupby(["buffer", "eval_task"], sort=False)}
    cps = [float(c) for c in change_points if float(c) != 0.0]
    ylabel = ylabel or ("Success rate" if value == "success" else RETURN_LABEL)
    with _style():
        fig, axes = _figure(len(tasks), sharex=True)
        handles: dict[str, Line2D] = {}
        for ax, task in zip(axes[0], tasks):
            for buf in buffers:
                rows = lines.get((buf, task))
                if rows is not None and len(rows):
                    handles.setdefault(buf, _draw_curve(ax, rows, buf, band))
            for cp in cps:
                _vline(ax, cp, color=CHANGE_POINT_COLOR, gid="change_point")
            for x, color in (extra_lines or {}).get(task, ()):
                _vline(ax, float(x), color=color, gid=f"extra:{color}", ls="--", lw=1.0)
            ax.set_title(task_labels[task] if 0 <= task < len(task_labels) else f"task {task}")
            ax.set_xlabel(STEP_LABEL)
            _step_axis(ax)
        axes[0][0].set_ylabel(ylabel)
        ordered = [b for b in buffers if b in handles]
        _shared_legend(fig, [handles[b] for b in ordered], [buffer_label(b) for b in ordered])
        if title:
            fig.suptitle(title)
    return fig


def plot_task_average(curves: pd.DataFrame, *, schedule_t: Sequence[float] | np.ndarray,
                      schedule_value: Sequence[float] | np.ndarray, value_label: str, title: str | None = None,
                      band: bool = True) -> Figure:
    """Mean over the test tasks of the evaluation reward vs env steps, with the schedule (Figs. 23, 25).

    ``curves`` is :func:`curiosity_paper.views.task_average_curves` (the figure's CSV): per buffer, seed and
    evaluation step the mean over the test tasks, with the mean over seeds and its 95 % bootstrap band,
    which each line draws. The schedule parameter (``schedule_value`` at times ``schedule_t``, e.g. the
    pendulum length of the sine setting) is a grey step line on a secondary y axis labelled
    ``value_label`` (the figure then has two Axes: the main one first, the twin second).
    """
    _check_curves(curves, (), "plot_task_average")
    buffers = order_buffers(curves["buffer"].unique())
    lines = {_group(k)[0]: rows for k, rows in curves.groupby(["buffer"], sort=False)}
    with _style():
        fig, axes = _figure(1, width=6.0, height=3.5)
        ax = axes[0][0]
        handles = [_draw_curve(ax, lines[b], b, band) for b in buffers]
        ax.set_xlabel(STEP_LABEL)
        ax.set_ylabel("Mean evaluation reward")
        _step_axis(ax)
        twin = ax.twinx()
        twin.grid(False)
        (sched,) = twin.plot(np.asarray(schedule_t, float), np.asarray(schedule_value, float), color="0.55",
                             drawstyle="steps-post", linewidth=1.0, label=value_label, gid="schedule")
        twin.set_ylabel(value_label)
        ax.set_zorder(twin.get_zorder() + 1)  # curves above the schedule
        ax.patch.set_visible(False)
        _shared_legend(fig, [*handles, sched], [*(buffer_label(b) for b in buffers), value_label])
        if title:
            fig.suptitle(title)
    return fig


# ------------------------------------------------------------------------------------------- composition
#: Columns of :func:`curiosity_paper.views.composition_snapshots` that the composition figure reads.
SNAPSHOT_COLUMNS = ("buffer", "seed", "step", "task", "share", "time", "mean_share")


def _check_snapshots(snapshots: pd.DataFrame, what: str) -> None:
    missing = [c for c in SNAPSHOT_COLUMNS if c not in snapshots.columns]
    if missing:
        raise ValueError(f"{what}: snapshots lack columns {missing}; pass the rows of one view at the panels' "
                         "times, curiosity_paper.views.composition_snapshots(shares, times), where shares is "
                         "curiosity_replay.analysis.metrics.composition_shares(comp_df, view=..., tasks=...), "
                         "not the composition table itself")


def _bar_heights(snapshots: pd.DataFrame, time: float, tasks: Sequence[int], names: Sequence[str]) -> np.ndarray:
    """tasks × buffers heights of one panel: the ``mean_share`` the view computed for that panel's time.

    A buffer none of whose seeds has a share there (NaN), or with no snapshot that near, gets no bar
    (height 0) (SPEC §5.2).
    """
    rows = snapshots[snapshots["time"] == time].drop_duplicates(["buffer", "task"])
    mean = rows.set_index(["buffer", "task"])["mean_share"].unstack("task")
    heights = np.zeros((len(tasks), len(names)))
    for j, buf in enumerate(names):
        if buf in mean.index:
            heights[:, j] = mean.loc[buf].reindex(tasks).fillna(0.0).to_numpy(dtype=float)
    return heights


def plot_composition(snapshots: pd.DataFrame, *, snapshot_times: Sequence[float], task_labels: Sequence[str],
                     buffers: Sequence[str] | None = None, view: str = "non_fifo", title: str | None = None) -> Figure:
    """Stacked bars of the buffer composition at each snapshot time (Figs. 10, 11, 15, 16, 18, 19).

    Args:
        snapshots: :func:`curiosity_paper.views.composition_snapshots` of one view's shares (``view="non_fifo"``,
            the paper's, or ``"whole"``) at ``snapshot_times``, the frame the figure's CSV comes from: each
            seed's shares at the panel's ``time`` and their ``mean_share`` over seeds, which the bars draw.
        snapshot_times: one panel per time, titled ``s = <time>``.
        task_labels: label of task ``k`` (0-based); tasks beyond them are labelled ``task <k>``.
        buffers: the bars and their order (default: every buffer in ``snapshots``, in the order of
            :data:`~curiosity_replay.algos.buffers.BUFFER_NAMES`).
        view: the view ``snapshots`` holds, for the y label ("Share of buffer", "(whole)" added for ``whole``).
        title: figure suptitle.

    One bar per buffer whose segments are the mean share over seeds of each task at that snapshot; seeds
    whose view is empty there are left out of the mean (SPEC §5.2). Each panel's ``ax.containers[k]`` is
    the bar container of task ``k`` (label = its task label), its ``j``-th patch the segment of the
    ``j``-th buffer. A listed buffer without any snapshot row (no run of it yet) is marked "no run".
    """
    if not snapshot_times:
        raise ValueError("plot_composition: no snapshot time")
    if view not in ("non_fifo", "whole"):
        raise ValueError(f"plot_composition: view must be 'non_fifo' or 'whole'; got {view!r}")
    _check_snapshots(snapshots, "plot_composition")
    tasks = list(range(len(task_labels)))
    extra = sorted(int(t) for t in snapshots["task"].unique() if int(t) not in tasks)
    tasks += extra
    labels = [*task_labels, *(f"task {t}" for t in extra)]
    names = list(buffers) if buffers is not None else order_buffers(snapshots["buffer"].unique())
    absent = [j for j, b in enumerate(names) if b not in set(snapshots["buffer"])]
    palette = sns.color_palette("Set2", max(len(tasks), 3))
    with _style():
        fig, axes = _figure(len(snapshot_times), width=max(2.8, 0.8 * len(names) + 0.8), height=3.2, sharey=True)
        x = np.arange(len(names))
        for ax, time in zip(axes[0], snapshot_times):
            heights = _bar_heights(snapshots, time, tasks, names)
            bottom = np.zeros(len(names))
            for k, label in enumerate(labels):
                ax.bar(x, heights[k], 0.7, bottom=bottom, color=palette[k % len(palette)], label=label,
                       edgecolor="white", linewidth=0.5)
                bottom = bottom + heights[k]
            for j in absent:  # an empty slot would read as "holds nothing"; say there is no run to read
                ax.text(j, 0.5, "no run", rotation=90, ha="center", va="center", color="0.45")
            ax.set_xticks(x, [buffer_label(b) for b in names])
            ax.set_ylim(0.0, 1.0)
            ax.set_title(f"s = {format_thousands(time)}")
            ax.grid(axis="x", visible=False)
        axes[0][0].set_ylabel(SHARE_LABEL + (" (whole)" if view == "whole" else ""))
        handles = [ax_c for ax_c in axes[0][0].containers]
        _shared_legend(fig, handles, labels, ncol=min(len(labels), 6))
        if title:
            fig.suptitle(title)
    return fig


# ------------------------------------------------------------------------------------------- detector
def downsample_mask(n: int, keep: np.ndarray | None = None, max_points: int = 20_000) -> np.ndarray:
    """Boolean mask of the rows to plot: every ``k``-th row (``k = ceil(n / max_points)``), the last row,
    and every row where ``keep`` is True; everything when ``n <= max_points``."""
    if n <= max_points:
        return np.ones(n, dtype=bool)
    k = math.ceil(n / max_points)
    mask = np.arange(n) % k == 0
    mask[-1] = True
    if keep is not None:
        mask |= np.asarray(keep, dtype=bool)
    return mask


def plot_detector_trace(detector_df: pd.DataFrame, *, boundaries_df: pd.DataFrame | None = None,
                        change_points: Iterable[float] = (), front_capacity: int = 0,
                        threshold: float | None = None, title: str | None = None,
                        max_points: int = 20_000) -> Figure:
    """The SNR task-change detector on one run (Fig. 2; SPEC §3.7, §5.3).

    x = offer index (the index of the transition offered to the long-term part). Panels, top to bottom:
    the curiosity value c (thin, light) with its rolling mean μ; snr (with a horizontal line at
    ``threshold`` when given); the candidate indicator (0/1 step plot). Detected boundaries
    (``boundaries_df.offer_index``, or the rows with ``boundary`` True when no table is given) are green
    vertical lines on every panel (gid ``boundary``). True change points are black dashed lines (gid
    ``change_point``) at offer index ``cp``: the k-th offered transition is the one of env step k (SPEC
    §5.3), so the first transition of the new task is offer ``cp``, and a detection's latency (SPEC §7
    item 5) is the gap between the two lines. A secondary x axis on top shows env time = offer index +
    C_f, when the buffer acts on the offer (it reaches the long-term part C_f pushes after it entered
    the front).

    Traces longer than ``max_points`` rows are thinned to every ``k``-th row, keeping every candidate and
    boundary row and the rows on either side of a change of the candidate flag (the step plot stays exact).
    """
    _require(detector_df, ("index", "value", "mean", "snr", "candidate"), "plot_detector_trace")
    df = detector_df.sort_values("index", kind="stable")
    x_all = df["index"].to_numpy(dtype=float)
    cand = df["candidate"].to_numpy(dtype=bool)
    bnd = df["boundary"].to_numpy(dtype=bool) if "boundary" in df else np.zeros(len(df), bool)
    flips = np.zeros(len(df), dtype=bool)
    if len(df) > 1:
        change = cand[1:] != cand[:-1]
        flips[1:] |= change
        flips[:-1] |= change
    mask = downsample_mask(len(df), cand | bnd | flips, max_points)
    x = x_all[mask]
    if boundaries_df is not None:
        b_idx = boundaries_df["offer_index"].to_numpy(dtype=float)
    else:
        b_idx = x_all[bnd]
    cps = [float(c) for c in change_points if float(c) != 0.0]
    cf = float(front_capacity)
    with _style():
        fig, axes = _figure(1, 3, width=8.0, height=1.9, sharex=True)
        top, mid, bot = axes[:, 0]
        top.plot(x, df["value"].to_numpy(dtype=float)[mask], color="0.6", linewidth=0.4, alpha=0.6,
                 label="curiosity c", gid="value")
        top.plot(x, df["mean"].to_numpy(dtype=float)[mask], color="#1F4E99", linewidth=1.2, label="mean μ",
                 gid="mean")
        top.set_ylabel("Curiosity")
        top.legend(loc="upper right", frameon=True, fontsize=9)
        mid.plot(x, df["snr"].to_numpy(dtype=float)[mask], color="#8172B3", linewidth=0.9, label="snr",
                 gid="snr")
        if threshold is not None:
            mid.axhline(float(threshold), color="0.3", linestyle=":", linewidth=1.0, gid="threshold",
                        label=f"threshold {threshold:g}")
            mid.legend(loc="upper right", frameon=True, fontsize=9)
        mid.set_ylabel("SNR")
        bot.step(x, cand[mask].astype(float), where="post", color="#DD8452", linewidth=0.9, gid="candidate")
        bot.set_ylim(-0.1, 1.1)
        bot.set_yticks([0, 1])
        bot.set_ylabel("Candidate")
        bot.set_xlabel("Offer index (step of the offered transition)")
        _step_axis(bot)
        for ax in (top, mid, bot):
            for b in b_idx:
                _vline(ax, float(b), color=BOUNDARY_COLOR, gid="boundary", lw=1.2)
            for cp in cps:
                _vline(ax, cp, color=CHANGE_POINT_COLOR, gid="change_point", ls="--")
        sec = top.secondary_xaxis("top", functions=(_shift(cf), _shift(-cf)))
        sec.set_xlabel(f"Env time (= offer index + {front_capacity})")
        sec.xaxis.set_major_formatter(FuncFormatter(format_steps))
        legend = [Line2D([], [], color=BOUNDARY_COLOR, lw=1.2, label="detected boundary"),
                  Line2D([], [], color=CHANGE_POINT_COLOR, ls="--", lw=1.0, label="true change point")]
        _shared_legend(fig, legend, ["detected boundary", "true change point"])
        if title:
            fig.suptitle(title)
    return fig


def _shift(delta: float) -> Callable[[Any], Any]:
    def f(v: Any) -> Any:
        return np.asarray(v, dtype=float) + delta

    return f


# ------------------------------------------------------------------------------------------- schedules
def plot_schedules(panels: Sequence[Mapping[str, Any]]) -> Figure:
    """Task parameter vs time, one row of panels (Figs. 5, 6, 8: schedules only, no runs).

    ``panels``: dicts ``{"t": times, "value": parameter, "title": str, "ylabel": str, "vlines": [x, ...]}``
    (``vlines`` optional: e.g. the composition-snapshot times of Figs. 18 / 19, grey dotted, gid
    ``vline``). The parameter is drawn as a post-step line, so a piecewise-constant schedule sampled at
    its change points is exact.
    """
    if not panels:
        raise ValueError("plot_schedules: no panel")
    with _style():
        fig, axes = _figure(len(panels), height=2.8)
        for ax, spec in zip(axes[0], panels):
            t = np.asarray(spec["t"], dtype=float)
            v = np.asarray(spec["value"], dtype=float)
            ax.step(t, v, where="post", color="#1F4E99", linewidth=1.2, gid="schedule")
            for xv in spec.get("vlines") or ():
                _vline(ax, float(xv), color="0.5", gid="vline", ls=":", lw=1.2)
            ax.set_title(str(spec.get("title", "")))
            ax.set_ylabel(str(spec.get("ylabel", "")))
            xlabel = str(spec.get("xlabel", STEP_LABEL))
            ax.set_xlabel(xlabel)
            if xlabel == STEP_LABEL:
                _step_axis(ax)
    return fig


def plot_change_point_fractions(rows: Sequence[tuple[str, Sequence[float]]]) -> Figure:
    """Prolonged-setting change points as a percentage of the lifetime (Fig. 7; SPEC §5.3).

    ``rows``: ``[(env label, [fractions in %]), ...]``, e.g. ``("Pendulum", [13.3, 80])``. Each row is a
    horizontal timeline from 0 to 100 % (top row first) with a marker and a "13.3 %" label at every
    change point.
    """
    if not rows:
        raise ValueError("plot_change_point_fractions: no row")
    with _style():
        fig, axes = _figure(1, width=6.5, height=0.6 * len(rows) + 1.0)
        ax = axes[0][0]
        for y, (_label, fracs) in enumerate(rows):
            ax.hlines(y, 0.0, 100.0, color="0.35", linewidth=2.0)
            ax.plot([0.0, 100.0], [y, y], "|", color="0.35", markersize=10)
            f = np.asarray(list(fracs), dtype=float)
            ax.plot(f, np.full(len(f), float(y)), "o", color=CHANGE_POINT_COLOR, markersize=6,
                    gid="change_point")
            for v in f:
                ax.annotate(f"{v:.1f} %", (v, y), xytext=(0, 6), textcoords="offset points", ha="center",
                            va="bottom", fontsize=9)
        ax.set_yticks(range(len(rows)), [str(r[0]) for r in rows])
        ax.set_ylim(len(rows) - 0.4, -0.6)
        ax.set_xlim(-3.0, 103.0)
        ax.set_xlabel("Share of lifetime (%)")
        ax.grid(axis="y", visible=False)
    return fig


def plot_handover(states: Sequence[Mapping[str, Any]], *, task_labels: Sequence[str] | None = None) -> Figure:
    """HRBTS before and after a task separation, from a real buffer's parts (Fig. 3).

    ``states``: ``[{"label": str, "parts": {part: {task id: count}}}, ...]`` as
    :func:`curiosity_paper.views.handover_states` returns them. One stacked bar per state; each segment
    is one part (front FIFO, ``sub0`` ... , ``residual``) of the height of its item count, coloured by
    the part's majority task, the residual hatched, and labelled with the part's name.
    """
    if not states:
        raise ValueError("plot_handover: no state")
    tasks = sorted({t for st in states for counts in st["parts"].values() for t in counts})
    palette = sns.color_palette("deep", max(len(tasks), 1))
    colour = {t: palette[i] for i, t in enumerate(tasks)}
    with _style():
        fig, axes = _figure(1, width=7.0, height=3.6)
        ax = axes[0][0]
        for x, st in enumerate(states):
            bottom = 0.0
            for part, counts in st["parts"].items():
                size = float(sum(counts.values()))
                if size <= 0:
                    continue
                major = max(counts, key=lambda t: counts[t])
                ax.bar(x, size, bottom=bottom, width=0.6, color=colour[major], edgecolor="white",
                       hatch="//" if part == "residual" else None, gid=f"part:{part}")
                ax.text(x, bottom + size / 2, f"{part}\n{int(size)}", ha="center", va="center", fontsize=8)
                bottom += size
        ax.set_xticks(range(len(states)), [str(st["label"]) for st in states])
        for label in ax.get_xticklabels():
            label.set_wrap(True)
        ax.set_ylabel("Transitions held")
        names = list(task_labels) if task_labels is not None else [f"task {t + 1}" for t in tasks]
        handles = [Patch(color=colour[t]) for t in tasks]
        _shared_legend(fig, handles, names[: len(tasks)], title="majority task of the part")
        ax.set_title("HRBTS parts around a task separation")
    return fig


# ------------------------------------------------------------------------------------------- saving
def axes_summary(fig: Figure) -> list[dict[str, str]]:
    """Title, x label and y label of every Axes of ``fig`` (in ``fig.axes`` order)."""
    return [{"title": ax.get_title(), "xlabel": ax.get_xlabel(), "ylabel": ax.get_ylabel()} for ax in fig.axes]


def save_figure(fig: Figure, out_dir: str | os.PathLike[str], artifact_id: str,
                sidecar: Mapping[str, Any]) -> dict[str, Path]:
    """Write ``<artifact_id>.png`` (150 dpi), ``.pdf`` and ``.json`` under ``out_dir`` and close ``fig``.

    The JSON is ``sidecar`` plus ``"axes"`` (:func:`axes_summary`) and ``"suptitle"``, dumped with sorted
    keys, indent 2 and ``default=str``. Every file goes to a temporary name in ``out_dir`` and is renamed
    into place (the results store's writer, mode 0644 from the umask), so a reader never sees a partial
    file. Returns ``{"png": ..., "pdf": ..., "json": ...}``.
    """
    if "axes" in sidecar:
        raise ValueError("sidecar must not contain the key 'axes' (it is filled from the figure)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {ext: out / f"{artifact_id}.{ext}" for ext in ("png", "pdf", "json")}
    try:
        for ext in ("png", "pdf"):
            buf = io.BytesIO()
            fig.savefig(buf, format=ext, dpi=150)
            atomic_write_bytes(paths[ext], buf.getvalue())
        supt = fig.get_suptitle() if hasattr(fig, "get_suptitle") else ""
        payload = {"suptitle": supt, **dict(sidecar), "axes": axes_summary(fig)}
        text = json.dumps(payload, sort_keys=True, indent=2, default=str) + "\n"
        atomic_write_bytes(paths["json"], text.encode())
    finally:
        _close(fig)
    return paths


def _close(fig: Figure) -> None:
    """Close ``fig``: through pyplot when pyplot manages it, else just drop its artists."""
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)
    else:
        fig.clear()
