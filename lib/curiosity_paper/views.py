"""What each figure family draws, derived from runs, configs, schedules, buffers and the paper's tables.

The notebooks (``notebooks/``) call these helpers between :mod:`curiosity_paper.reproduce` (which
finds the runs) and :mod:`curiosity_paper.plots` (which draws): the curves of the reward figures with
their bootstrap bands (Figs. 12-14, 17, 20-25), the composition bars at the snapshot times (Figs. 10,
11, 15, 16, 18, 19), snapshot and detection times scaled to the profile, the burst lines of the frequent
setting, the schedule panels of Figs. 5-8, the HRBTS hand-over states of Fig. 3, and the
paper-beside-ours phase tables (Tables 5-9) and hyper-parameter tables (Tables 2-4). A figure's view is
its one computed value: the notebook writes the figure's CSV from it and :mod:`curiosity_paper.plots`
draws that same frame. Nothing here trains or plots.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np
import pandas as pd

from curiosity_paper.labels import buffer_label, env_label
from curiosity_replay.algos.buffers import make_buffer
from curiosity_replay.analysis import metrics
from curiosity_replay.experiments.config import RunConfig, load_config, paper_dir
from curiosity_replay.tasks.schedules import (
    CAPTION_SNAPSHOT_TIMES,
    ENVS,
    PROLONGED_SEGMENTS,
    TOTAL_STEPS,
    make_schedule,
    scale_time,
)

#: SPEC §7 item 5: a detection counts for a change point g if it falls in [g, g + W), W = 10 000 steps
#: at the paper's time scale.
DETECTION_WINDOW = 10_000
DETECTOR_BUFFERS = ("hrbts", "hcb_ts")
_ENV_LABELS = {"pendulum": "Pendulum", "hopper": "Hopper", "walker2d": "Walker2d", "metaworld": "Meta-World"}
_SETTING_LABELS = {"prolonged": "prolonged", "frequent": "frequent, short-lived", "sine": "sine"}


# ------------------------------------------------------------------------------------ parameters
def task_labels(cfg: RunConfig) -> list[str]:
    """Axis and legend labels of the three test tasks: ``l = 1.0`` (Pendulum), ``p = 0.75``, task names."""
    return [name.replace("=", " = ") for name in cfg.task_names]


def check_panels(panels: Sequence[int], labels: Sequence[str]) -> list[int]:
    """Test-task indices to draw: ``[]`` means all of them.

    Raises:
        ValueError: an index that is not a test task, naming the allowed ones.
    """
    allowed = list(range(len(labels)))
    chosen = list(panels) if panels else allowed
    bad = [p for p in chosen if isinstance(p, bool) or not isinstance(p, int) or p not in allowed]
    if bad or len(set(chosen)) != len(chosen):
        pairs = ", ".join(f"{i} ({lab})" for i, lab in zip(allowed, labels, strict=True))
        raise ValueError(f"panels must be distinct test-task indices from {pairs} ([] = all); got {list(panels)!r}")
    return chosen


def check_detector_buffers(buffers: Sequence[str]) -> None:
    """Fig. 2 needs a detector: only ``hrbts`` and ``hcb_ts`` have one (``oracle`` is told the boundaries).

    Raises:
        ValueError: another buffer was asked for.
    """
    bad = [b for b in buffers if b not in DETECTOR_BUFFERS]
    if bad:
        raise ValueError(f"buffers {bad} have no detector trace; use one of {', '.join(DETECTOR_BUFFERS)}")


def scaled_snapshot_times(cfg: RunConfig, times: Iterable[int]) -> list[int]:
    """The paper's composition-snapshot times (Figs. 10, 11, 15, 16, 18, 19) at the profile's time scale.

    Raises:
        ValueError: a time at which the runs take no snapshot, listing the ones they take.
    """
    out = [scale_time(int(t), cfg.time_scale) for t in times]
    taken = cfg.schedule.snapshot_times
    missing = [t for t in out if t not in taken]
    if missing or not out:
        raise ValueError(f"snapshot_times {list(times)} scale to {out} at time_scale {cfg.time_scale}; the runs take "
                         f"snapshots at {list(taken)} only (paper times: change points, T and the captions' times)")
    return out


def scaled_detection_window(cfg: RunConfig) -> int:
    """SPEC §7 item 5's matching window W (10 000 paper steps) at the profile's time scale."""
    return max(1, scale_time(DETECTION_WINDOW, cfg.time_scale))


def burst_lines(cfg: RunConfig) -> dict[int, list[tuple[int, str]]]:
    """Figs. 20/21: per test task, a green line at the start and a red line at the end of each of its
    windows in the schedule (its bursts, and the dominant task's long windows)."""
    sched = cfg.schedule
    tasks = sched.segment_tasks  # type: ignore[attr-defined]  # frequent schedules are piecewise
    lines: dict[int, list[tuple[int, str]]] = {i: [] for i in range(len(sched.test_values))}
    for (start, end), task in zip(sched.windows, tasks, strict=True):
        if start > 0:
            lines[int(task)].append((int(start), "green"))
        if end < sched.total_steps:
            lines[int(task)].append((int(end), "red"))
    return lines


def _check_one_experiment(frame: pd.DataFrame, what: str) -> None:
    """Raise when ``frame`` mixes runs of different env / setting / profile (their curves would be averaged)."""
    for key in ("env", "setting", "profile"):
        if key in frame.columns and frame[key].nunique(dropna=False) > 1:
            raise ValueError(f"{what}: frame mixes several values of {key!r} ({sorted(map(str, frame[key].unique()))});"
                             " filter it to one experiment first")


def return_curves(eval_df: pd.DataFrame, panels: Sequence[int] | None = None, value: str = "return") -> pd.DataFrame:
    """The numbers of a reward figure (Figs. 12, 13, 14, 17, 20, 21, 22, 24): what it draws and its CSV holds.

    Args:
        eval_df: the ``eval`` table of one experiment (one row per evaluation episode).
        panels: the 0-based test tasks drawn (default: all).
        value: the episode column (``success`` for Meta-World's success rate).

    Returns:
        :func:`curiosity_replay.analysis.metrics.eval_curve` of the ``panels`` (one row per buffer, seed,
        test task and evaluation step) with its :func:`~curiosity_replay.analysis.metrics.curve_bands`:
        the mean over seeds each line draws and the 95 % bootstrap band around it.

    Raises:
        ValueError: ``eval_df`` mixes experiments or lacks a column.
    """
    _check_one_experiment(eval_df, "return_curves")
    curve = metrics.eval_curve(eval_df, value)
    if panels is not None:
        curve = curve[curve["eval_task"].isin(list(panels))].reset_index(drop=True)
    return metrics.curve_bands(curve, value)


def task_average_curves(eval_df: pd.DataFrame, value: str = "return") -> pd.DataFrame:
    """The numbers of the task-average figure (Figs. 23, 25): what it draws and its CSV holds.

    Returns:
        :func:`curiosity_replay.analysis.metrics.task_average` of the ``eval`` table (per buffer, seed and
        evaluation step, the mean over the test tasks) with its
        :func:`~curiosity_replay.analysis.metrics.curve_bands` per buffer.

    Raises:
        ValueError: ``eval_df`` mixes experiments or lacks a column.
    """
    _check_one_experiment(eval_df, "task_average_curves")
    average = metrics.task_average(metrics.eval_curve(eval_df, value), value)
    return metrics.curve_bands(average, value, by=("buffer",))


#: Columns of :func:`curiosity_replay.analysis.metrics.composition_shares` that a composition figure needs.
SHARE_COLUMNS = ("buffer", "seed", "step", "task", "share")


def _check_shares(shares: pd.DataFrame, what: str) -> None:
    missing = [c for c in SHARE_COLUMNS if c not in shares.columns]
    if missing:
        raise ValueError(f"{what}: shares lacks columns {missing}; pass the shares of one view, "
                         "curiosity_replay.analysis.metrics.composition_shares(comp_df, view=..., tasks=...), "
                         "not the composition table itself")


def _nearest_snapshot(shares: pd.DataFrame, time: float, tolerance: float) -> np.ndarray:
    """Mask of the rows at the logged step nearest ``time`` within ``tolerance``, per (buffer, seed).

    Ties (two steps equally far) go to the later step. A (buffer, seed) without a step that near has no row.
    """
    if shares.empty:
        return np.zeros(0, dtype=bool)
    dist = (shares["step"].astype(float) - float(time)).abs()
    near = dist <= tolerance
    if not near.any():
        return np.zeros(len(shares), dtype=bool)
    keys = [shares["buffer"], shares["seed"]]
    best = dist.where(near).groupby(keys).transform("min")
    at_best = near & (dist == best)
    latest = shares["step"].where(at_best).groupby(keys).transform("max")
    return (at_best & (shares["step"] == latest)).to_numpy()


def composition_snapshots(shares: pd.DataFrame, snapshot_times: Sequence[float], tolerance: float = 0
                          ) -> pd.DataFrame:
    """The numbers of a composition figure (Figs. 10, 11, 15, 16, 18, 19): what its bars draw and its CSV holds.

    Args:
        shares: one view's shares, :func:`curiosity_replay.analysis.metrics.composition_shares` (columns
            buffer, seed, step, task, count, share; one row per snapshot × task).
        snapshot_times: the panels' times.
        tolerance: a time matches, per (buffer, seed), the logged step nearest it within this many steps
            (0: the exact step only; 1 for the as-run times 110 976 / 146 157 of Fig. 18).

    Returns:
        The matching rows of ``shares``, in its order and unchanged (an empty view keeps its rows with
        share NaN, SPEC §5.2), with two columns added: ``time``, the panel's time the row belongs to, and
        ``mean_share``, the bar's segment: the mean share over the seeds of that buffer, task and panel
        whose view is not empty there (NaN where none is).

    Raises:
        ValueError: ``shares`` lacks a column of :data:`SHARE_COLUMNS`.
    """
    _check_shares(shares, "composition_snapshots")
    parts = [shares[_nearest_snapshot(shares, time, tolerance)].assign(time=time) for time in snapshot_times]
    rows = pd.concat(parts) if parts else shares.iloc[:0].assign(time=0)
    rows = rows.sort_index(kind="stable")
    # transform("mean") skips NaN as the bar's mean must: a seed with an empty view has no say (SPEC §5.2).
    rows["mean_share"] = rows.groupby(["time", "buffer", "task"], sort=False)["share"].transform("mean")
    return rows


def concat(frames: Iterable[pd.DataFrame]) -> pd.DataFrame:
    """``pd.concat`` that keeps going on an empty list (returns an empty frame)."""
    frames = [f for f in frames if len(f)]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def thin_trace(trace: pd.DataFrame, max_rows: int = 5000) -> pd.DataFrame:
    """The numbers behind Fig. 2: every k-th offer (about ``max_rows``) plus every boundary, without the
    warm-up rows where the rolling window is not yet full (μ, σ undefined)."""
    cols = [c for c in ("index", "step", "env_time", "value", "mean", "std", "snr", "candidate", "quiet_count",
                        "boundary") if c in trace.columns]
    frame = trace[cols].dropna(subset=[c for c in ("mean", "std", "snr") if c in cols])
    if frame.empty:
        return frame.reset_index(drop=True)
    every = max(1, len(frame) // max_rows)
    keep = np.zeros(len(frame), bool)
    keep[::every] = True
    if "boundary" in frame.columns:
        keep |= frame["boundary"].to_numpy(bool)
    out = frame[keep].reset_index(drop=True)
    for col in ("candidate", "boundary"):
        if col in out.columns:
            out[col] = out[col].astype(np.int8)
    return out


# ---------------------------------------------------------------------------------- paper tables
def seed_counts(runs: pd.DataFrame) -> str:
    """The seeds behind a figure or table, per buffer, for its title, so a title states the real count.

    ``runs`` is the index of :meth:`~curiosity_paper.context.ArtifactContext.ensure_runs` (columns
    buffer, seed). Gives ``"3 seeds per buffer"`` when every buffer has the same count, else the count of
    each, e.g. ``"seeds per buffer: FIFO 3, HRB 2"``.

    Raises:
        ValueError: ``runs`` lacks the buffer or seed column, or is empty.
    """
    if not {"buffer", "seed"} <= set(runs.columns) or runs.empty:
        raise ValueError(f"runs must be a non-empty frame with columns buffer and seed; got columns "
                         f"{list(runs.columns)} and {len(runs)} rows")
    counts = runs.groupby("buffer", sort=False)["seed"].nunique()
    if counts.nunique() == 1:
        n = int(counts.iloc[0])
        return f"{n} seed{'s' if n != 1 else ''} per buffer"
    return "seeds per buffer: " + ", ".join(f"{buffer_label(b)} {int(n)}" for b, n in counts.items())


def phase_tables_both(eval_df: pd.DataFrame, phases: Sequence[Sequence[int]]) -> pd.DataFrame:
    """Tables 5-9 with both phase statistics of SPEC §2 v side by side, so neither reading hides the other.

    ``mean``/``std`` are the whole-window statistic (``stat="mean"``: the mean over every evaluation in
    [start, end)); ``end_mean``/``end_std`` the late-phase one (``stat="end"``: the last evaluation at or
    before the window's end, which is what a task reached by the end of its phase). Shape: one row per
    phase × test task × buffer, as :func:`curiosity_replay.analysis.metrics.phase_table`.
    """
    whole = metrics.phase_table(eval_df, phases, stat="mean")
    late = metrics.phase_table(eval_df, phases, stat="end").rename(columns={"mean": "end_mean", "std": "end_std"})
    keys = ["phase", "phase_task", "eval_task", "buffer", "n_seeds"]
    return whole.merge(late[[*keys, "end_mean", "end_std"]], on=keys, how="left", validate="one_to_one")


def read_reported(file_name: str) -> pd.DataFrame:
    """One of the paper's Appendix C tables from ``paper/reported/`` (columns phase, phase_task,
    eval_task, buffer, mean, std, dominant).

    Raises:
        ValueError: no such file, listing the files there are.
    """
    folder = paper_dir() / "reported"
    files = sorted(p.name for p in folder.glob("*.csv"))
    if file_name not in files:
        raise ValueError(f"unknown reported table {file_name!r}; allowed: {', '.join(files)}")
    return pd.read_csv(folder / file_name)


def beside_paper(ours: pd.DataFrame, paper: pd.DataFrame) -> pd.DataFrame:
    """Our phase table (:func:`curiosity_replay.analysis.metrics.phase_table`) with the paper's mean and std of
    the same (phase, test task, buffer) beside each row (``paper_mean``, ``paper_std``, ``dominant``)."""
    left = ours.assign(buffer_label=ours["buffer"].map(buffer_label))
    right = paper.rename(columns={"mean": "paper_mean", "std": "paper_std", "buffer": "buffer_label",
                                  "phase_task": "paper_phase_task"})
    merged = left.merge(right, on=["phase", "eval_task", "buffer_label"], how="left")
    return merged.drop(columns=["buffer_label"])


def _mean_std(mean: float, std: float, one_seed: bool) -> str:
    """``mean ± std``; one seed has no spread, so its value stands alone."""
    return f"{mean:.1f}" if one_seed else f"{mean:.1f} ± {std:.1f}"


def phase_table_markdown(table: pd.DataFrame, labels: Sequence[str], title: str) -> str:
    """Tables 5-9 as Markdown: one block per phase, a row per test task, a column per buffer; each cell
    is ``ours ± std`` over seeds (the whole-window mean; with an ``end_mean`` column, the late-phase
    statistic below it) with the paper's ``mean ± std`` below that."""
    buffers = list(dict.fromkeys(table["buffer"]))
    late = "end_mean" in table.columns
    lines = [f"### {title}", "", "Each cell: ours, mean ± std over seeds (one seed: its value) of the whole-window "
             "mean (SPEC §2 v)"
             + ("; below it `end`, the late-phase statistic (the last evaluation at or before the window's end)"
                if late else "") + "; below that, the paper's.", ""]
    for phase, block in table.groupby("phase", sort=True):
        task = int(block["phase_task"].iloc[0])
        lines += [f"**Phase {phase}** (learner on task {task}: {labels[task - 1]})", "",
                  "| test task | " + " | ".join(buffer_label(b) for b in buffers) + " |",
                  "|---|" + "---|" * len(buffers)]
        for eval_task, rows in block.groupby("eval_task", sort=True):
            cells = []
            for b in buffers:
                row = rows[rows["buffer"] == b]
                if row.empty:
                    cells.append("–")
                    continue
                r = row.iloc[0]
                paper = ("–" if pd.isna(r.get("paper_mean")) else f"{r['paper_mean']:.1f} ± {r['paper_std']:.1f}")
                one = r.get("n_seeds") == 1
                end = f"<br>end {_mean_std(r['end_mean'], r['end_std'], one)}" if late else ""
                cells.append(f"{_mean_std(r['mean'], r['std'], one)}{end}<br>paper {paper}")
            lines.append(f"| {labels[int(eval_task) - 1]} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def hyperparameter_markdown(rows: pd.DataFrame, title: str) -> str:
    """Tables 2-4 as Markdown: the printed rows (one column per environment section), then the rows
    the paper does not print."""
    lines = [f"### {title}", ""]
    for printed, heading in ((True, "Rows the paper prints"), (False, "Rows the paper does not print (SPEC rows)")):
        part = rows[rows["printed"] == printed]
        if part.empty:
            continue
        sections = list(dict.fromkeys(part["section"]))
        grid = part.pivot_table(index="row", columns="section", values="value", aggfunc="first", sort=False)
        grid = grid.reindex(index=list(dict.fromkeys(part["row"])), columns=sections)
        lines += [f"**{heading}**", "", "| row | " + " | ".join(sections) + " |", "|---|" + "---|" * len(sections)]
        for row, values in grid.iterrows():
            cells = ["" if pd.isna(v) else str(v).replace("|", "\\|") for v in values]
            lines.append(f"| {row} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------- schedules
def _schedule_panel(env: str, setting: str, title: str, *, fraction: bool = False,
                    vlines: Sequence[int] = ()) -> dict[str, Any]:
    sched = make_schedule(env, setting)
    t = np.unique(np.concatenate([np.linspace(0, sched.total_steps - 1, 3000).astype(int),
                                  np.asarray(sched.change_points, int),
                                  np.maximum(np.asarray(sched.change_points, int) - 1, 0)]))
    value = sched.values_array(t)
    x = t / sched.total_steps * 100 if fraction else t
    return {"t": x, "value": value, "title": title, "vlines": list(vlines),
            "ylabel": f"{env_label(sched.env)} {'length' if env == 'pendulum' else 'power'}",
            "xlabel": "% of the lifetime" if fraction else "Environment steps"}


def schedule_view(view: str) -> tuple[Any, pd.DataFrame]:
    """Panels and the numbers behind Figs. 5-8, from the schedules the runs use (paper time scale).

    ``frequent`` (Fig. 5), ``pendulum_settings`` (Fig. 6), ``fractions`` (Fig. 7) or ``drift`` (Fig. 8).

    Returns:
        ``(panels, data)``: for ``fractions`` a list of ``(env label, [change points in % of T])``,
        otherwise a list of panel dicts for :func:`curiosity_paper.plots.plot_schedules`; ``data`` has
        one row per drawn point.

    Raises:
        ValueError: an unknown view.
    """
    if view == "fractions":
        rows = []
        for env in ENVS:
            cps, _ = PROLONGED_SEGMENTS[env]
            rows.append((_ENV_LABELS[env], [100 * c / TOTAL_STEPS[env] for c in cps[1:]]))
        data = pd.DataFrame([{"env": label, "change_point": i + 1, "percent": p}
                             for label, fr in rows for i, p in enumerate(fr)])
        return rows, data
    if view == "frequent":
        panels = [_schedule_panel(env, "frequent", f"({c}) {_ENV_LABELS[env]}, frequent short-lived",
                                  vlines=CAPTION_SNAPSHOT_TIMES.get((env, "frequent", "table4"), ()))
                  for c, env in (("a", "pendulum"), ("b", "hopper"))]
    elif view == "pendulum_settings":
        panels = [_schedule_panel("pendulum", s, f"({c}) {_SETTING_LABELS[s]}")
                  for c, s in (("a", "prolonged"), ("b", "frequent"), ("c", "sine"))]
    elif view == "drift":
        panels = [_schedule_panel("pendulum", s, f"{_SETTING_LABELS[s].capitalize()} drift", fraction=True)
                  for s in ("prolonged", "frequent", "sine")]
    else:
        raise ValueError(f"unknown view {view!r}; allowed: frequent, pendulum_settings, fractions, drift")
    data = concat(pd.DataFrame({"panel": p["title"], "t": p["t"], "value": p["value"]}) for p in panels)
    return panels, data


# ---------------------------------------------------------------------------------- Fig. 3 states
def handover_states(cfg: RunConfig | None = None, seed: int = 0) -> tuple[list[dict[str, Any]], pd.DataFrame]:
    """Fig. 3 from a real buffer: an ``oracle`` HRBTS of the profile's N is offered four tasks of N
    transitions each, with the boundaries forced at the task starts (SPEC §6's synthetic stream, one
    task longer). Its parts are read just before the third boundary takes effect (three sub-reservoirs
    full), right after it (the old sub-reservoirs have handed their lowest-key items to the residual,
    where the new task's items take their place), while the new task fills, and at the end (four
    equal sub-reservoirs).

    A boundary at step t takes effect when the transition of step t leaves the front FIFO, C_f pushes
    later (SPEC §2 e).

    Returns:
        ``(states, data)``: ``states`` is a list of ``{"label", "parts": {part: {task: count}}}``;
        ``data`` one row per (state, part, task) with the count.
    """
    cfg = cfg if cfg is not None else load_config("pendulum", "prolonged", "quick")
    n = cfg.buffer_size
    starts = [0, n, 2 * n, 3 * n]
    buf = make_buffer("oracle", n, 1, 1, seed, fifo_frac=cfg.fifo_frac, oracle_boundaries=starts[1:])
    front = cfg.front_size
    # After push p (of step p - 1) the front holds steps p - C_f ... p - 1; the push of step 3N + C_f
    # evicts step 3N, the boundary's transition, into the long-term part.
    marks = {starts[3] + front: "before the\n4th boundary",
             starts[3] + front + 1: "right after it:\nhand-over to\nthe residual",
             starts[3] + front + n // 10: "task 4 under way:\nits items replace\nthe residual's",
             4 * n: "end: four equal\nsub-reservoirs"}
    states, rows, pushed = [], [], 0
    for stop in sorted(marks):
        steps = np.arange(pushed, stop, dtype=np.int64)
        if len(steps):
            task = np.searchsorted(starts, steps, side="right") - 1
            obs = steps[:, None].astype(np.float32)
            buf.add(obs, np.zeros((len(steps), 1), np.float32), np.zeros(len(steps), np.float32), obs,
                    np.zeros(len(steps), bool), task=task, step=steps)
            pushed = stop
        parts = buf.composition_by_part()
        states.append({"label": marks[stop], "step": stop, "parts": parts})
        for part, counts in parts.items():
            for t, c in sorted(counts.items()):
                rows.append({"state": marks[stop], "step": stop, "part": part, "task": t + 1, "count": c})
    return states, pd.DataFrame(rows)


# ------------------------------------------------------------------------ policy-free composition
#: Buffers whose content does not depend on what the learner does: which transitions they keep is a
#: function of the task sequence and the buffer's own random numbers only (no curiosity, no detector).
POLICY_FREE_BUFFERS = ("fifo", "hrb", "mtr", "oracle")


def synthetic_composition(cfg: RunConfig, buffer: str, seed: int = 0) -> pd.DataFrame:
    """Composition of ``buffer`` fed the schedule's task sequence with no learner (SPEC §6's stream at
    the run's sizes): a check of the runs' composition tables, and the ``oracle`` reference (HRBTS
    with the true boundaries) for the detector-driven buffers.

    Returns:
        Columns step (every snapshot time of the schedule), task, count and share of the non-FIFO
        part (the whole buffer for ``fifo`` and ``mtr``).

    Raises:
        ValueError: ``buffer`` keeps transitions by curiosity or a detector (hrbts, hcb, hcb_ts).
    """
    if buffer not in POLICY_FREE_BUFFERS:
        raise ValueError(f"{buffer!r} depends on the learner's curiosity; allowed: {', '.join(POLICY_FREE_BUFFERS)}")
    kwargs = cfg.buffer_kwargs()
    capacity = kwargs.pop("capacity")
    buf = make_buffer(buffer, capacity, 1, 1, seed, **kwargs)
    tasks = cfg.schedule.task_ids(np.arange(cfg.total_steps))
    rows, pushed = [], 0
    for stop in [t for t in cfg.schedule.snapshot_times if t > 0]:
        steps = np.arange(pushed, stop, dtype=np.int64)
        obs = steps[:, None].astype(np.float32)
        buf.add(obs, np.zeros((len(steps), 1), np.float32), np.zeros(len(steps), np.float32), obs,
                np.zeros(len(steps), bool), task=tasks[pushed:stop], step=steps)
        pushed = stop
        counts = buf.composition_counts(exclude_fifo=True)
        total = sum(counts.values())
        rows += [{"step": stop, "task": t, "count": c, "share": c / total} for t, c in sorted(counts.items())]
    return pd.DataFrame(rows, columns=["step", "task", "count", "share"])
