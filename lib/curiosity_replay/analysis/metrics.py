"""Evaluation metrics: the paper's phase tables and the extra metrics of SPEC §7.

All functions take the tidy frames that :meth:`curiosity_replay.experiments.results.ResultsStore.load_table` returns
(run key columns run_id, env, setting, buffer, seed, profile prepended to each run's table) and are pure:
numpy / scipy / pandas only, no plotting, no I/O. A run is identified by (buffer, seed); filter the frame
to one env, setting and profile first (a frame in which one (buffer, seed) maps to several run_ids is
rejected).

Conventions. Task ids in the inputs are 0-based (SPEC §3.0). :func:`phase_table` writes the paper's 1-based
"Task 1…3" numbering (phase, phase_task, eval_task) so that its rows line up with the paper's Tables 5-9;
every other function keeps the 0-based ids of its input.

Contents:

* Paper tables and curves (SPEC §2 v, §4.4, §4.6, §5.2): :func:`eval_curve`, :func:`task_average`,
  :func:`curve_bands` (the mean over seeds and its bootstrap band that a curve figure draws and its CSV
  holds), :func:`phase_table`.
* SPEC §7: :func:`smoothed` (p̄), :func:`forgetting` (item 2), :func:`detection_scores`,
  :func:`detection_table` (item 5), :func:`composition_shares`, :func:`evenness`, :func:`min_share_ratio`,
  :func:`evenness_table` (item 6; views of SPEC §2 t, §5.2).

The estimators these tables feed (IQM, the bootstrap intervals of SPEC §5.2 and §7 item 4, the
probability of improvement) live in :mod:`curiosity_replay.analysis.stats`, the one home of the
bootstrap that the report and the figures share.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from curiosity_replay.analysis import stats
from curiosity_replay.validation import check_int

__all__ = [
    "BAND_COLUMNS",
    "composition_shares",
    "curve_bands",
    "detection_scores",
    "detection_table",
    "eval_curve",
    "evenness",
    "evenness_table",
    "forgetting",
    "min_share_ratio",
    "phase_table",
    "smoothed",
    "task_average",
]

RUN_KEYS = ("buffer", "seed")
CURVE_KEYS = ("buffer", "seed", "eval_task")
SNAPSHOT_KEYS = ("buffer", "seed", "step")
#: What :func:`curve_bands` adds to each row of a curve: the mean over seeds at that step, the 95 %
#: percentile-bootstrap band around it, and how many seeds have a value there.
BAND_COLUMNS = ("mean_over_seeds", "band_low", "band_high", "n_seeds")

# --------------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------------


def _require_columns(frame: pd.DataFrame, columns: Iterable[str], what: str) -> None:
    missing = [c for c in columns if c not in frame.columns]
    if missing:
        raise ValueError(f"{what} frame lacks column(s) {missing}; it has {list(frame.columns)}")


def _check_one_run_per_key(frame: pd.DataFrame, what: str) -> None:
    """Reject frames in which one (buffer, seed) holds several runs (e.g. two envs or profiles mixed)."""
    if "run_id" not in frame.columns or frame.empty:
        return
    n_runs = frame.groupby(list(RUN_KEYS), sort=False)["run_id"].nunique()
    bad = n_runs[n_runs > 1]
    if len(bad):
        buffer, seed = bad.index[0]
        raise ValueError(f"{what} frame holds {int(bad.iloc[0])} runs for buffer={buffer!r}, seed={seed}; "
                         "filter it to one env, setting and profile first")


def _whole_steps(name: str, values: Any, *, hint: str = "") -> np.ndarray:
    """``values`` as a 1-D int64 array of env steps or task ids: integers, or floats that are whole numbers.

    A cast to int64 would truncate 1.5 to 1 (and read True as 1), so fractional, non-finite, bool and
    non-numeric values are refused, naming ``name``. A bool inside a list or tuple is looked for one by one,
    as numpy would turn ``(True, 20)`` into integers.
    """
    if isinstance(values, (list, tuple)) and any(isinstance(v, (bool, np.bool_)) for v in values):
        raise ValueError(f"{name} must be whole numbers, not bools; got {values!r}")
    arr = np.asarray(values)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D list of whole numbers; got shape {arr.shape}")
    if arr.size == 0:
        return np.empty(0, np.int64)
    tail = f"; {hint}" if hint else ""
    if arr.dtype.kind not in "iuf":  # bool ("b") is not a step either
        raise ValueError(f"{name} must be whole numbers (integers); got dtype {arr.dtype}{tail}")
    if arr.dtype.kind == "f":
        whole = np.isfinite(arr) & (arr == np.floor(arr))
        if not whole.all():
            raise ValueError(f"{name} must be whole numbers; got {arr[~whole][:3]} (first non-integral "
                             f"values){tail}")
    return arr.astype(np.int64)


def _whole_step(name: str, value: Any) -> int:
    """One env step or task id, checked as :func:`_whole_steps` checks each of many."""
    return int(_whole_steps(name, [value])[0])


def _pair(name: str, item: Any) -> tuple[int, int]:
    """A (start, end) window or a (start, task) pair of whole numbers."""
    values = _whole_steps(name, item, hint="pass a (start, end) or (start, task) pair")
    if values.size != 2:
        raise ValueError(f"{name} must be a pair of whole numbers; got {item!r}")
    return int(values[0]), int(values[1])


def _first_seen(values: pd.Series) -> list[Any]:
    return list(pd.unique(values))


def _order_key(values: pd.Series, order: Sequence[Any]) -> pd.Series:
    rank = {v: i for i, v in enumerate(order)}
    return values.map(rank)


# --------------------------------------------------------------------------------------------------
# Evaluation curves and the paper's phase tables (SPEC §2 v)
# --------------------------------------------------------------------------------------------------


def eval_curve(eval_df: pd.DataFrame, value: str = "return") -> pd.DataFrame:
    """Per-evaluation score: the mean over episodes of ``value`` at each evaluation step.

    Args:
        eval_df: the ``eval`` table, one row per episode; needs columns buffer, seed, eval_task, step and
            ``value`` (default ``return``; ``success`` gives the Meta-World success rate, SPEC §7).

    Returns:
        One row per (buffer, seed, eval_task, step) with columns buffer, seed, eval_task, step, ``value``
        (the episode mean), sorted by buffer (order of first appearance), seed, eval_task, step. This is
        p_i(e) of SPEC §7 on raw returns; the paper's curves (SPEC §5.2) are its mean over seeds.
    """
    _require_columns(eval_df, (*CURVE_KEYS, "step", value), "eval")
    _check_one_run_per_key(eval_df, "eval")
    order = _first_seen(eval_df["buffer"])
    frame = eval_df[[*CURVE_KEYS, "step", value]].copy()
    frame[value] = frame[value].astype(np.float64)
    curve = frame.groupby([*CURVE_KEYS, "step"], sort=False, as_index=False)[value].mean()
    curve = curve.sort_values(["seed", "eval_task", "step"], kind="stable")
    curve = curve.sort_values("buffer", key=lambda s: _order_key(s, order), kind="stable")
    return curve.reset_index(drop=True)


def task_average(curve: pd.DataFrame, value: str = "return") -> pd.DataFrame:
    """Per seed and evaluation step, the mean over the test tasks of :func:`eval_curve` (Figs. 23, 25).

    Args:
        curve: output of :func:`eval_curve` (columns buffer, seed, eval_task, step, ``value``).

    Returns:
        One row per (buffer, seed, step) with columns buffer, seed, step, ``value``, sorted by buffer
        (order of first appearance), seed, step.
    """
    _require_columns(curve, (*CURVE_KEYS, "step", value), "curve")
    order = _first_seen(curve["buffer"])
    # Within a group the rows keep the curve's order (eval_task ascending), so every mean sums the same
    # numbers in the same order however the groups are sorted.
    out = curve.groupby(["buffer", "seed", "step"], sort=False, as_index=False)[value].mean()
    out = out.sort_values(["seed", "step"], kind="stable")
    out = out.sort_values("buffer", key=lambda s: _order_key(s, order), kind="stable")
    return out.reset_index(drop=True)


def _group_key(group: Any) -> tuple[Any, ...]:
    return group if isinstance(group, tuple) else (group,)


def curve_bands(curve: pd.DataFrame, value: str = "return", by: Sequence[str] = ("buffer", "eval_task")
                ) -> pd.DataFrame:
    """The curve a figure draws: mean over seeds with its 95 % bootstrap band, beside every seed's value.

    Per group of ``by`` and evaluation step: the mean over the seeds with a value there and the percentile
    interval of :func:`curiosity_replay.analysis.stats.bootstrap_mean_bands` (the report's resample count
    :data:`~curiosity_replay.analysis.stats.N_RESAMPLES` and seed 0, so each step's band is the report's
    :func:`~curiosity_replay.analysis.stats.bootstrap_mean_ci` of those seeds; SPEC §5.2). Seeds enter
    the bootstrap in ascending order.

    Args:
        curve: one row per (``by``, seed, step) with column ``value``: :func:`eval_curve`, or
            :func:`task_average` with ``by=("buffer",)``.
        value: the per-seed column.
        by: the columns that name one line (a buffer, and the test task of a panel).

    Returns:
        ``curve``'s rows and columns in its order, with :data:`BAND_COLUMNS` added: ``mean_over_seeds``,
        ``band_low``, ``band_high`` (equal to the mean where one seed has a value) and ``n_seeds``,
        repeated on the row of every seed of that line and step.

    Raises:
        ValueError: a column is missing, or two rows share a (``by``, seed, step).
    """
    keys = [*by, "seed", "step"]
    _require_columns(curve, (*keys, value), "curve")
    if curve.duplicated(keys).any():
        raise ValueError(f"curve holds several rows for one ({', '.join(keys)}); pass one value per seed and "
                         "step, e.g. metrics.eval_curve(eval_df)")
    pieces = []
    for group, rows in curve.groupby(list(by), sort=False):
        table = rows.pivot(index="seed", columns="step", values=value).sort_index().sort_index(axis=1)
        values = table.to_numpy(dtype=np.float64)
        mean, low, high = stats.bootstrap_mean_bands(values)
        piece = pd.DataFrame({"step": table.columns, BAND_COLUMNS[0]: mean, BAND_COLUMNS[1]: low,
                              BAND_COLUMNS[2]: high, BAND_COLUMNS[3]: np.isfinite(values).sum(axis=0)})
        for name, key in zip(by, _group_key(group), strict=True):
            piece.insert(0, name, key)
        pieces.append(piece)
    if not pieces:
        return curve.assign(**{c: pd.Series(dtype=np.int64 if c == "n_seeds" else np.float64) for c in BAND_COLUMNS})
    bands = pd.concat(pieces, ignore_index=True)
    out = curve.drop(columns=[c for c in BAND_COLUMNS if c in curve.columns])
    return out.merge(bands, on=[*by, "step"], how="left", validate="many_to_one")


def phase_table(eval_df: pd.DataFrame, phases: Sequence[Sequence[int]], *, stat: str = "mean",
                std_ddof: int = 0, buffers: Sequence[str] | None = None, value: str = "return") -> pd.DataFrame:
    """Per-phase statistic of Tables 5-9, mean and std over seeds (SPEC §2 v; windows of SPEC §4.4 / §4.6).

    For each seed and test task the per-evaluation score p(e) (mean over episodes, :func:`eval_curve`) is
    reduced over the phase window [start, end):

    * ``stat="mean"`` (default): the mean of p(e) over every evaluation time e with start ≤ e < end.
    * ``stat="end"``: p(e) at the last evaluation time e ≤ end (SPEC §2 v's alternative). That evaluation
      may precede ``start`` when the window is shorter than the evaluation interval.

    Then the mean and the std with ``std_ddof`` (default 0, population std, as SPEC §2 v) over the seeds.

    Args:
        eval_df: the ``eval`` table (one row per episode; columns buffer, seed, eval_task, step, ``value``).
        phases: (start, end, task) triples, task 0-based, e.g. ``schedule.phases`` (SPEC §4.4 / §4.6).
        stat: ``"mean"`` or ``"end"``.
        std_ddof: delta degrees of freedom of the std over seeds (1 gives the sample std; NaN for one seed).
        buffers: output order (and selection) of buffers; default: order of first appearance.
        value: episode column to average (``return``; ``success`` for Meta-World).

    Returns:
        Columns phase (1-based), phase_task (1-based), eval_task (1-based), buffer, mean, std, n_seeds; one
        row per phase × test task × buffer, ordered by phase, eval_task, buffer.

    Raises:
        ValueError: on a malformed phase, an unknown ``stat`` or buffer, a ``std_ddof`` that is not an int
            >= 0, or when a phase window holds no evaluation for some (buffer, seed, test task)
            (``stat="end"``: no evaluation at or before end).
    """
    if stat not in ("mean", "end"):
        raise ValueError(f"stat must be 'mean' or 'end'; got {stat!r}")
    std_ddof = check_int("std_ddof", std_ddof, 0, hint="0 for the population std (SPEC §2 v), 1 for the sample std")
    curve = eval_curve(eval_df, value)
    order = _first_seen(curve["buffer"])
    if buffers is not None:
        unknown = [b for b in buffers if b not in order]
        if unknown:
            raise ValueError(f"buffer(s) {unknown} not in the eval frame; it has {order}")
        order = list(buffers)
        curve = curve[curve["buffer"].isin(order)]
    groups = curve[list(CURVE_KEYS)].drop_duplicates()
    out = []
    for number, phase in enumerate(phases, start=1):
        triple = _whole_steps(f"phase {number}", phase, hint="phases are (start, end, task) triples")
        if triple.size != 3:
            raise ValueError(f"phase {number} must be (start, end, task); got {tuple(phase)}")
        start, end, task = (int(v) for v in triple)
        if not 0 <= start < end or task < 0:
            raise ValueError(f"phase {number} must be (start, end, task) with 0 <= start < end, task >= 0; "
                             f"got {tuple(phase)}")
        if stat == "mean":
            window = curve[(curve["step"] >= start) & (curve["step"] < end)]
            per_seed = window.groupby(list(CURVE_KEYS), sort=False, as_index=False)[value].mean()
        else:
            window = curve[curve["step"] <= end]
            per_seed = window.groupby(list(CURVE_KEYS), sort=False, as_index=False).last()
        merged = groups.merge(per_seed[[*CURVE_KEYS, value]], on=list(CURVE_KEYS), how="left")
        missing = merged[merged[value].isna()]
        if len(missing):
            row = missing.iloc[0]
            where = f"[{start}, {end})" if stat == "mean" else f"at or before {end}"
            raise ValueError(f"phase {number} {where} contains no evaluation for buffer={row['buffer']!r}, "
                             f"seed={row['seed']}, eval_task={row['eval_task']} ({len(missing)} such series); "
                             "check the phase windows against the evaluation interval")
        agg = merged.groupby(["buffer", "eval_task"], sort=False)[value].agg(
            mean="mean", std=lambda s: float(np.std(s.to_numpy(), ddof=std_ddof)) if len(s) > std_ddof
            else math.nan, n_seeds="count").reset_index()
        agg.insert(0, "phase_task", task + 1)
        agg.insert(0, "phase", number)
        out.append(agg)
    columns = ["phase", "phase_task", "eval_task", "buffer", "mean", "std", "n_seeds"]
    if not out:
        return pd.DataFrame(columns=columns)
    table = pd.concat(out, ignore_index=True)
    table["eval_task"] = table["eval_task"].astype(np.int64) + 1
    table["n_seeds"] = table["n_seeds"].astype(np.int64)
    table["_b"] = _order_key(table["buffer"], order)
    table = table.sort_values(["phase", "eval_task", "_b"], kind="stable")
    return table[columns].reset_index(drop=True)


# --------------------------------------------------------------------------------------------------
# Smoothing and forgetting (SPEC §7, item 2)
# --------------------------------------------------------------------------------------------------


def smoothed(curve: pd.DataFrame, window: int = 3, value: str = "return") -> pd.DataFrame:
    """p̄(τ): the mean of the last ``window`` evaluations at or before τ (SPEC §7 "Smoothing"), per series.

    Args:
        curve: output of :func:`eval_curve` (columns buffer, seed, eval_task, step, ``value``).
        window: number of evaluations averaged (3 in SPEC §7). The first window−1 evaluations of a series
            average the fewer evaluations available.

    Returns:
        A copy of ``curve`` sorted by buffer (first appearance), seed, eval_task, step, with an added column
        ``smoothed`` = p̄ at each evaluation step. p̄(τ) for any τ is the ``smoothed`` value at the last
        evaluation step ≤ τ.
    """
    window = check_int("window", window, 1)
    _require_columns(curve, (*CURVE_KEYS, "step", value), "curve")
    order = _first_seen(curve["buffer"])
    out = curve.sort_values([*CURVE_KEYS[1:], "step"], kind="stable")
    out = out.sort_values("buffer", key=lambda s: _order_key(s, order), kind="stable").reset_index(drop=True)
    out["smoothed"] = (out.groupby(list(CURVE_KEYS), sort=False)[value]
                       .transform(lambda s: s.rolling(int(window), min_periods=1).mean()))
    return out


def _value_at(series: pd.DataFrame, tau: int) -> float:
    """The ``smoothed`` value at the last evaluation step ≤ tau of one (sorted) series; NaN if none."""
    steps = series["step"].to_numpy()
    i = int(np.searchsorted(steps, tau, side="right")) - 1
    return float(series["smoothed"].to_numpy()[i]) if i >= 0 else math.nan


def forgetting(eval_df: pd.DataFrame, exposures: Mapping[int, Sequence[tuple[int, int]]], total_steps: int, *,
               window: int = 3, value: str = "return") -> pd.DataFrame:
    """Forgetting F_i = p̄_i(end_i) − p̄_i(T) per run and test task (SPEC §7 item 2, Continual World form).

    Computed on raw (un-normalised) episode returns: SPEC §7's normalised score needs the single-task
    reference runs (R_ref,i), which are a separate experiment; F on raw returns has the return's units.
    Positive F means the task was forgotten.

    end_i is the end of task i's last exposure window. The evaluation at step end_i (taken after end_i env
    steps, i.e. at the end of that window) is included in p̄_i(end_i). Tasks whose last exposure ends at
    (or after) T, and tasks not in ``exposures``, are excluded.

    Args:
        eval_df: the ``eval`` table (one row per episode).
        exposures: task (0-based) → its exposure windows [(start, end), …], e.g. built from
            ``zip(schedule.windows, schedule.segment_tasks)``.
        total_steps: T.
        window: smoothing window of :func:`smoothed` (3).
        value: episode column (``return``; ``success`` for Meta-World).

    Returns:
        Columns buffer, seed, eval_task (0-based), end (= end_i), forgetting; one row per run and eligible
        task, sorted by buffer (first appearance), seed, eval_task.

    Raises:
        ValueError: when a series has no evaluation at or before end_i.
    """
    total_steps = check_int("total_steps", total_steps, 1, hint="T, the run's length in env steps")
    last_end: dict[int, int] = {}
    for task, windows in exposures.items():
        task_id = _whole_step("exposures' task ids", task)
        ends = [end for start, end in (_pair(f"task {task_id}'s exposure window", w) for w in windows) if end > start]
        if ends:
            last_end[task_id] = max(ends)
    eligible = {t: e for t, e in last_end.items() if e < total_steps}
    curve = smoothed(eval_curve(eval_df, value), window, value)
    rows = []
    for (buffer, seed, task), series in curve.groupby(list(CURVE_KEYS), sort=False):
        if int(task) not in eligible:
            continue
        end = eligible[int(task)]
        at_end = _value_at(series, end)
        if math.isnan(at_end):
            raise ValueError(f"no evaluation at or before end={end} for buffer={buffer!r}, seed={seed}, "
                             f"eval_task={task}")
        rows.append((buffer, seed, task, end, at_end - _value_at(series, total_steps)))
    return pd.DataFrame(rows, columns=["buffer", "seed", "eval_task", "end", "forgetting"])


# --------------------------------------------------------------------------------------------------
# Buffer composition and evenness (SPEC §2 t, §5.2, §7 item 6)
# --------------------------------------------------------------------------------------------------


def _check_counts(count: pd.Series) -> None:
    """Reject composition counts that are not whole numbers >= 0 (``astype(int64)`` would truncate them)."""
    if pd.api.types.is_bool_dtype(count) or not pd.api.types.is_numeric_dtype(count):
        raise ValueError(f"composition count must hold whole numbers of transitions; got dtype {count.dtype}")
    c = count.to_numpy(dtype=np.float64)
    bad = ~np.isfinite(c) | (c < 0) | (c != np.floor(c))
    if bad.any():
        raise ValueError(f"composition count must hold whole numbers >= 0 (transitions per task and part); got "
                         f"{count[bad].iloc[0]!r} in {int(bad.sum())} row(s); pass the composition table's raw "
                         "counts, not shares")


def composition_shares(comp_df: pd.DataFrame, *, view: str = "non_fifo",
                       tasks: Sequence[int] | None = None) -> pd.DataFrame:
    """Share of each task in the buffer at every snapshot (SPEC §2 t, §5.2; Figs. 10, 11, 15, 16, 18, 19).

    Views:

    * ``"non_fifo"`` (the paper's view, SPEC §5.2): the sum over the parts with ``is_fifo`` False, i.e. the
      long-term part without the front FIFO. Fallback: a buffer none of whose rows in ``comp_df`` (over
      all seeds and snapshots) belongs to a non-FIFO part is the plain FIFO baseline, whose single part
      ``fifo`` is the whole buffer; its non-FIFO view is the whole buffer.
    * ``"whole"``: the sum over all parts.

    Args:
        comp_df: the ``composition`` table (columns buffer, seed, step, part, is_fifo, task, count); rows with
            count 0 may be absent. Part labels are opaque.
        view: ``"non_fifo"`` or ``"whole"``.
        tasks: the task ids (0-based) to report at every snapshot; default: every task id in ``comp_df``.
            Missing (buffer, seed, step, task) combinations get count 0.

    Returns:
        Columns buffer, seed, step, task, count, share: one row per snapshot (every (buffer, seed, step) in
        ``comp_df``) × task. Shares sum to 1 over the tasks of a snapshot whose view is non-empty and are
        NaN where the view is empty (e.g. a hybrid before any transition has left its front).

    Raises:
        ValueError: on an unknown view, when ``comp_df`` holds a task not in ``tasks``, or when a count is
            not a whole number >= 0.
    """
    if view not in ("non_fifo", "whole"):
        raise ValueError(f"view must be 'non_fifo' or 'whole'; got {view!r}")
    _require_columns(comp_df, (*SNAPSHOT_KEYS, "is_fifo", "task", "count"), "composition")
    _check_one_run_per_key(comp_df, "composition")
    all_tasks = sorted(int(t) for t in pd.unique(comp_df["task"]))
    if tasks is None:
        universe = all_tasks
    else:
        universe = sorted({int(t) for t in tasks})
        extra = sorted(set(all_tasks) - set(universe))
        if extra:
            raise ValueError(f"composition holds task(s) {extra} not in tasks={list(tasks)}")
    _check_counts(comp_df["count"])
    order = _first_seen(comp_df["buffer"])
    is_fifo = comp_df["is_fifo"].astype(bool)
    if view == "whole":
        chosen = comp_df
    else:
        has_long = comp_df.loc[~is_fifo, "buffer"].unique()
        chosen = comp_df[~is_fifo | ~comp_df["buffer"].isin(has_long)]
    snapshots = comp_df[list(SNAPSHOT_KEYS)].drop_duplicates()
    grid = snapshots.merge(pd.DataFrame({"task": np.asarray(universe, dtype=np.int64)}), how="cross")
    counts = (chosen.assign(task=chosen["task"].astype(np.int64), count=chosen["count"].astype(np.int64))
              .groupby([*SNAPSHOT_KEYS, "task"], sort=False, as_index=False)["count"].sum())
    out = grid.merge(counts, on=[*SNAPSHOT_KEYS, "task"], how="left")
    out["count"] = out["count"].fillna(0).astype(np.int64)
    total = out.groupby(list(SNAPSHOT_KEYS), sort=False)["count"].transform("sum").astype(np.float64)
    out["share"] = out["count"] / total.where(total > 0)
    out = out.sort_values(["seed", "step", "task"], kind="stable")
    out = out.sort_values("buffer", key=lambda s: _order_key(s, order), kind="stable")
    return out[["buffer", "seed", "step", "task", "count", "share"]].reset_index(drop=True)


#: How far the shares given to :func:`evenness` / :func:`min_share_ratio` may sum from 1 (float rounding only).
_SHARE_SUM_TOL = 1e-6


def _seen_shares(shares: Any, k_seen: int) -> np.ndarray:
    p = np.asarray(shares, dtype=np.float64).ravel()
    k_seen = check_int("k_seen", k_seen, 1)
    if p.size != k_seen:
        raise ValueError(f"shares must hold exactly the k_seen={k_seen} seen tasks' shares; got {p.size} values")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError(f"shares must be finite and >= 0; got {p}")
    total = float(p.sum())
    if abs(total - 1.0) > _SHARE_SUM_TOL:
        raise ValueError(f"shares must sum to 1 over the k_seen={k_seen} seen tasks; got {p} (sum {total:g}); "
                         "pass fractions, not counts or percentages: divide by their total (counts / counts.sum())")
    return p


def evenness(shares: Any, k_seen: int) -> float:
    """Evenness E = −Σ p_i ln p_i / ln K_seen over the K_seen seen tasks (SPEC §7 item 6).

    Args:
        shares: shape (k_seen,): the buffer shares of the tasks that have had any exposure so far (in any
            order; a task with zero share contributes 0). Tasks not yet seen hold no data and are left out.
            Fractions that sum to 1 (within 1e-6), not counts or percentages.
        k_seen: K_seen ≥ 1.

    Returns:
        E in [0, 1]: 1 for equal shares, 0 when one task holds everything; 1 when K_seen = 1.

    Raises:
        ValueError: ``shares`` does not hold k_seen finite values >= 0 that sum to 1.
    """
    p = _seen_shares(shares, k_seen)
    if k_seen == 1:
        return 1.0
    nz = p[p > 0]
    return float(-(nz * np.log(nz)).sum() / math.log(k_seen))


def min_share_ratio(shares: Any, k_seen: int) -> float:
    """Min-share ratio K_seen · min_i p_i over the K_seen seen tasks (SPEC §7 item 6): 1 when even.

    Args:
        shares: shape (k_seen,), summing to 1, as for :func:`evenness`. k_seen: K_seen ≥ 1.

    Raises:
        ValueError: as :func:`evenness`.
    """
    p = _seen_shares(shares, k_seen)
    return float(k_seen * p.min())


def _segment_starts(change_points: Sequence[Any]) -> list[tuple[int, int]]:
    pairs: list[tuple[int, int]] = []
    for j, item in enumerate(change_points):
        if isinstance(item, (tuple, list)):
            pairs.append(_pair(f"segment {j}", item))
        else:
            pairs.append((_whole_step(f"segment {j}'s start", item), j))
    starts = [s for s, _ in pairs]
    if any(b <= a for a, b in zip(starts, starts[1:])) or any(s < 0 for s in starts):
        raise ValueError(f"segment starts must be >= 0 and strictly increasing; got {starts}")
    return pairs


def evenness_table(comp_df: pd.DataFrame, change_points: Sequence[int] | Sequence[tuple[int, int]], *,
                   view: str = "non_fifo") -> pd.DataFrame:
    """Evenness and min-share ratio at every composition snapshot (SPEC §7 item 6).

    The schedule is given as its segment starts:

    * a list of change points ``[0, c_1, c_2, …]``: segment j is task j (the prolonged setting, no
      revisits); or
    * a list of (start, task) pairs, task 0-based, for schedules that revisit tasks, e.g.
      ``list(zip(schedule.change_points, schedule.segment_tasks))`` for the frequent setting. For the sine
      setting pass the steps where the nearest-value task id changes, with the new id.

    The tasks seen at snapshot s are those of the segments with start < s (a snapshot holds the state
    after s pushes, SPEC §3.0, so a snapshot at a change point c has not seen the task starting at c).
    K_seen counts distinct seen tasks. Snapshots with K_seen = 0 (s = 0) are skipped; snapshots whose
    view is empty get NaN.

    Args:
        comp_df: the ``composition`` table (see :func:`composition_shares`).
        change_points: segment starts as above.
        view: ``"non_fifo"`` (with the FIFO-baseline fallback of :func:`composition_shares`) or ``"whole"``.

    Returns:
        Columns buffer, seed, step, k_seen, evenness, min_share_ratio; one row per snapshot with s > 0.

    Raises:
        ValueError: when a snapshot holds data of a task that the schedule has not shown yet (a mismatched
            schedule), or on malformed segment starts.
    """
    pairs = _segment_starts(change_points)
    _require_columns(comp_df, (*SNAPSHOT_KEYS, "is_fifo", "task", "count"), "composition")
    universe = {t for _, t in pairs} | {int(t) for t in pd.unique(comp_df["task"])}
    shares = composition_shares(comp_df, view=view, tasks=sorted(universe))
    rows = []
    for (buffer, seed, step), snap in shares.groupby(list(SNAPSHOT_KEYS), sort=False):
        seen = sorted({t for s, t in pairs if s < int(step)})
        if not seen:
            continue
        p = dict(zip(snap["task"].astype(int), snap["share"]))
        counts = dict(zip(snap["task"].astype(int), snap["count"]))
        unseen = [t for t, c in counts.items() if c > 0 and t not in seen]
        if unseen:
            raise ValueError(f"snapshot step={step} of buffer={buffer!r}, seed={seed} holds task(s) {unseen} "
                             f"that the schedule has not shown before step {step}; check the schedule")
        vec = np.array([p.get(t, 0.0) for t in seen], dtype=np.float64)
        if np.isnan(vec).any():
            e = r = math.nan
        else:
            e, r = evenness(vec, len(seen)), min_share_ratio(vec, len(seen))
        rows.append((buffer, seed, step, len(seen), e, r))
    return pd.DataFrame(rows, columns=["buffer", "seed", "step", "k_seen", "evenness", "min_share_ratio"])


# --------------------------------------------------------------------------------------------------
# Task-boundary detection (SPEC §7 item 5)
# --------------------------------------------------------------------------------------------------


def detection_scores(detections: Sequence[int] | np.ndarray, change_points: Sequence[int], *,
                     window: int = 10_000) -> dict[str, Any]:
    """Precision, recall and latency of detected task boundaries (SPEC §7 item 5).

    Ground truth G = the change points other than 0. Detection d (the step of the triggering transition)
    is a true positive for g_j if it is the first detection in [g_j, g_j + min(W, g_{j+1} − g_j)) (the
    last g_j: [g_j, g_j + W)); every other detection is a false positive. The windows are disjoint, so a
    detection matches at most one g_j.

    Args:
        detections: detection steps (whole numbers), shape (|D|,), any order.
        change_points: the schedule's change points (0 may be included and is dropped), strictly increasing.
        window: W in env steps (10 000).

    Returns:
        dict with precision = TP/|D| (NaN if |D| = 0), recall = TP/|G| (NaN if |G| = 0), mean_latency =
        mean of d − g_j over true positives (NaN if none), latencies (list of d − g_j, in order of g_j),
        tp, fp, n_detections, n_truth.

    Raises:
        ValueError: ``detections`` is not a 1-D list of whole steps, or the change points are malformed.
    """
    window = check_int("window", window, 1)
    truth = [int(c) for c in _whole_steps("change_points", list(change_points)) if c != 0]
    if any(b <= a for a, b in zip(truth, truth[1:])) or any(c < 0 for c in truth):
        raise ValueError(f"change points must be >= 0 and strictly increasing; got {list(change_points)}")
    d = np.sort(_whole_steps("detections", detections, hint="pass the boundaries table's step column unchanged"))
    latencies: list[int] = []
    for j, g in enumerate(truth):
        hi = g + (min(int(window), truth[j + 1] - g) if j + 1 < len(truth) else int(window))
        i = int(np.searchsorted(d, g, side="left"))
        if i < d.size and d[i] < hi:
            latencies.append(int(d[i]) - g)
    tp = len(latencies)
    n_det = int(d.size)
    return {
        "precision": tp / n_det if n_det else math.nan,
        "recall": tp / len(truth) if truth else math.nan,
        "mean_latency": float(np.mean(latencies)) if latencies else math.nan,
        "latencies": latencies,
        "tp": tp,
        "fp": n_det - tp,
        "n_detections": n_det,
        "n_truth": len(truth),
    }


def detection_table(boundaries_df: pd.DataFrame, change_points: Sequence[int], *, window: int = 10_000,
                    front_capacity: int | None = None, runs: pd.DataFrame | None = None) -> pd.DataFrame:
    """:func:`detection_scores` per run from the ``boundaries`` table (SPEC §7 item 5, §5.1 item 4).

    Args:
        boundaries_df: the ``boundaries`` table (columns buffer, seed, step; n_subreservoirs optional). A run
            without detections has no rows here, so pass ``runs`` to list it.
        change_points: the schedule's change points (0 dropped).
        window: W (10 000).
        front_capacity: C_f; when given, adds mean_decision_latency = mean_latency + C_f (the buffer reacts
            when the triggering transition leaves the front).
        runs: optional frame with columns buffer, seed listing every run to report (e.g.
            ``ResultsStore.index(buffer=["hrbts"])``); runs in it without detections get precision NaN,
            recall 0.

    Returns:
        One row per run (union of ``runs`` and the runs in ``boundaries_df``): buffer, seed, n_detections, tp,
        fp, precision, recall, mean_latency, [mean_decision_latency], and n_subreservoirs (the count after the
        last logged boundary, 1 for a run without detections) when ``boundaries_df`` has that column or is
        empty. Sorted by buffer (first appearance), seed.
    """
    capacity = None if front_capacity is None else check_int("front_capacity", front_capacity, 0, hint="C_f")
    has_rows = not boundaries_df.empty
    if has_rows:
        _require_columns(boundaries_df, (*RUN_KEYS, "step"), "boundaries")
        _check_one_run_per_key(boundaries_df, "boundaries")
    keys = []
    if runs is not None:
        _require_columns(runs, RUN_KEYS, "runs")
        keys += list(runs[list(RUN_KEYS)].itertuples(index=False, name=None))
    if has_rows:
        keys += list(boundaries_df[list(RUN_KEYS)].itertuples(index=False, name=None))
    keys = list(dict.fromkeys(keys))
    with_n_sub = (not has_rows) or "n_subreservoirs" in boundaries_df.columns
    groups = dict(iter(boundaries_df.groupby(list(RUN_KEYS), sort=False))) if has_rows else {}
    rows = []
    for buffer, seed in keys:
        g = groups.get((buffer, seed))
        steps = g["step"].to_numpy() if g is not None else np.empty(0, np.int64)
        sc = detection_scores(steps, change_points, window=window)
        row: dict[str, Any] = {"buffer": buffer, "seed": seed, "n_detections": sc["n_detections"], "tp": sc["tp"],
                               "fp": sc["fp"], "precision": sc["precision"], "recall": sc["recall"],
                               "mean_latency": sc["mean_latency"]}
        if capacity is not None:
            row["mean_decision_latency"] = sc["mean_latency"] + capacity
        if with_n_sub:
            if g is None or g.empty:
                row["n_subreservoirs"] = 1
            else:
                sort_col = "offer_index" if "offer_index" in g.columns else "step"
                row["n_subreservoirs"] = int(g.sort_values(sort_col)["n_subreservoirs"].iloc[-1])
        rows.append(row)
    columns = ["buffer", "seed", "n_detections", "tp", "fp", "precision", "recall", "mean_latency"]
    if capacity is not None:
        columns.append("mean_decision_latency")
    if with_n_sub:
        columns.append("n_subreservoirs")
    table = pd.DataFrame(rows, columns=columns)
    if table.empty:
        return table
    order = list(dict.fromkeys(b for b, _ in keys))
    table = table.sort_values("seed", kind="stable")
    table = table.sort_values("buffer", key=lambda s: _order_key(s, order), kind="stable")
    return table.reset_index(drop=True)
