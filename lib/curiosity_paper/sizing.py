"""The profile sizing check: is a profile's first window long enough for SAC to learn the first task?

A shortened profile keeps every ratio of the paper (N / T, C_f / window, k / window) but cuts the number of
updates per task. When it cuts too far SAC never learns the first task before it changes, and the claims
about forgetting that task cannot be tested (the Pendulum profile at 0.3 showed it first). The check: FIFO,
seed 0, on the first task alone (setting ``prolonged_first``: T = the first change point) for the window.
The window W is long enough when the mean evaluation score on the first task over the last fifth of the
window (the evaluations at steps s with 0.8 W <= s <= W) reaches :data:`TARGET_FRACTION` of the paper's
printed phase-1 mean for FIFO on that task (Tables 6 and 7, ``paper/reported/``); Meta-World's table is not
printed, so there the success rate on reach at W must reach :data:`METAWORLD_SUCCESS`.

One run at a longer window also answers the check for every shorter one of a scale s (window s W_paper)
when the two runs agree step for step up to s W_paper: FIFO evicts nothing before N, and the seed alone sets
every random stream (evaluation included), so they agree while s W_paper <= N of both runs and their
evaluation settings are the same. :func:`scale_rows` reads only those scales from a run.

``python -m curiosity_paper sizing --results DIR`` prints, for each sizing run it finds, the curve and the
verdict per scale (Markdown, as ``paper/DEVIATIONS.md`` quotes it).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from dataclasses import dataclass

import pandas as pd

from curiosity_paper.views import read_reported
from curiosity_replay import paths
from curiosity_replay.analysis import metrics
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, StoredRun
from curiosity_replay.experiments.status import check_results_folder
from curiosity_replay.tasks.schedules import PROLONGED_SEGMENTS, scale_time

#: The share of the paper's phase-1 FIFO mean that the last fifth of the window must reach.
TARGET_FRACTION = 0.5
#: Meta-World: the success rate on reach at the end of its window (no printed table to take half of).
METAWORLD_SUCCESS = 0.5
#: The paper's results table of each env's prolonged setting (``paper/reported/``).
REPORTED = {"pendulum": "table5_pendulum_prolonged.csv", "hopper": "table6_hopper_prolonged.csv",
            "walker2d": "table7_walker_prolonged.csv"}
#: The scales a run is read at (time_scale = buffer_scale), besides its own.
SCALES = (0.3, 0.4, 0.5, 0.6, 0.7, 0.75, 0.8, 0.9, 1.0)
#: The setting of a sizing run (the first task alone for its window).
SETTING = "prolonged_first"


@dataclass(frozen=True)
class Target:
    """What the last fifth of a window must reach: ``value`` (``return`` or ``success``) >= ``threshold``."""

    value: str
    threshold: float
    source: str


def target(env: str) -> Target:
    """The check's bar for ``env`` (see the module docstring), with the sentence that says where it is from."""
    if env == "metaworld":
        return Target("success", METAWORLD_SUCCESS, f"success rate on reach >= {METAWORLD_SUCCESS} at the window's end "
                                                    "(the paper prints no Meta-World table)")
    table = read_reported(REPORTED[env])
    row = table[(table["phase"] == 1) & (table["eval_task"] == 1) & (table["buffer"] == "FIFO")]
    paper = float(row["mean"].iloc[0])
    # Returns of Pendulum are negative: "half of the paper's" then means twice as far from zero.
    threshold = paper * TARGET_FRACTION if paper > 0 else paper / TARGET_FRACTION
    return Target("return", threshold, f"{TARGET_FRACTION:g} of the paper's phase-1 FIFO mean {paper:g} on the "
                                       f"first task ({REPORTED[env]})")


def window_score(curve: pd.DataFrame, window: int, value: str) -> float:
    """Mean of ``value`` over the evaluations at steps in [0.8 ``window``, ``window``] (``curve``: columns
    step and ``value``, one row per evaluation of the first task); for ``success``, the last evaluation at or
    before ``window``.

    Raises:
        ValueError: no evaluation falls in that range.
    """
    if value == "success":
        inside = curve[curve["step"] <= window].sort_values("step").tail(1)
    else:
        inside = curve[(curve["step"] >= 0.8 * window) & (curve["step"] <= window)]
    if inside.empty:
        raise ValueError(f"no evaluation of the first task in [{0.8 * window:g}, {window}]; evaluate more often")
    return float(inside[value].mean())


def first_task_curve(run: StoredRun, value: str) -> pd.DataFrame:
    """The run's evaluation curve on its first task: columns step and ``value`` (mean over episodes)."""
    evals = run.table("eval").assign(buffer=run.meta["buffer"], seed=run.meta["seed"])
    curve = metrics.eval_curve(evals, value)
    first = run.meta["config"]["phases"][0][2]
    return curve[curve["eval_task"] == first][["step", value]].reset_index(drop=True)


def readable_scales(env: str, run_cfg: dict, scales: Sequence[float] = SCALES) -> list[float]:
    """The scales whose first window the run answers step for step (module docstring): its own scale, and
    for a sizing run, every scale whose window is no longer than the run's and no longer than N of both runs
    (its evaluation settings are the quick profile's, which every scale of that profile shares). A
    prolonged run's first window is its first task alone, so the FIFO run of a grid answers the check at its
    own scale."""
    paper_window = PROLONGED_SEGMENTS[env][0][1]
    paper_n = load_config(env, "prolonged", "paper").buffer_size
    own = float(run_cfg["time_scale"])
    sizing = run_cfg["schedule_variant"] == "first_task"  # a grid's run evaluates as its own profile only
    out = []
    for s in sorted({*scales, own}):
        window = scale_time(paper_window, s)
        prefix = window <= run_cfg["phases"][0][1] and window <= min(run_cfg["buffer_size"], s * paper_n)
        if s == own or (sizing and prefix):
            out.append(s)
    return out


def scale_rows(run: StoredRun) -> pd.DataFrame:
    """One row per readable scale: scale, window, score (the last fifth's mean), threshold, passes, and
    ``relative``: the share of the paper window's gain over the untrained policy (the evaluation at step 0)
    that the window reaches (NaN when the run does not reach the paper's window).

    The relative reading exists because absolute MuJoCo returns are not the paper's PyBullet returns (SPEC
    §4.2): when no window reaches the paper's printed level, it still says whether a shorter window learns
    the first task about as far as the paper's window does on this simulator."""
    env = run.meta["env"]
    bar = target(env)
    curve = first_task_curve(run, bar.value)
    paper_window = PROLONGED_SEGMENTS[env][0][1]
    untrained = float(curve.loc[curve["step"] == 0, bar.value].mean())
    scales = readable_scales(env, run.meta["config"])
    full = window_score(curve, paper_window, bar.value) if 1.0 in scales else float("nan")
    rows = []
    for s in scales:
        window = scale_time(paper_window, s)
        score = window_score(curve, window, bar.value)
        gain = full - untrained
        rows.append({"scale": s, "window": window, "score": score, "threshold": bar.threshold,
                     "passes": bool(score >= bar.threshold),
                     "relative": (score - untrained) / gain if gain > 0 else float("nan")})
    return pd.DataFrame(rows)


def sizing_runs(store: ResultsStore) -> list[StoredRun]:
    """The finished runs of ``store`` that answer the check: the sizing runs (FIFO on the first task alone)
    and the FIFO seed-0 run of each prolonged grid (whose first window is the first task alone)."""
    def answers(run: StoredRun) -> bool:
        m = run.meta
        variant = m.get("config", {}).get("schedule_variant")
        return m.get("buffer") == "fifo" and m.get("seed") == 0 and m.get("setting") in ("prolonged", SETTING) and \
            variant in ("first_task", "table4")
    return [r for r in store.runs() if answers(r)]


def describe(run: StoredRun) -> list[str]:
    """Markdown: the run, its curve on the first task and the verdict per readable scale."""
    env, bar = run.meta["env"], target(run.meta["env"])
    curve = first_task_curve(run, bar.value)
    points = ", ".join(f"{int(s):,}: {v:.2f}" if bar.value == "success" else f"{int(s):,}: {v:.0f}"
                       for s, v in zip(curve["step"], curve[bar.value], strict=True))
    rows = scale_rows(run)
    kind = "sizing run" if run.meta["config"]["schedule_variant"] == "first_task" else "prolonged grid's FIFO seed 0"
    steps = run.meta["config"]["total_steps"]
    lines = [f"**{env}**, {run.meta['profile']} profile, {kind} (run `{run.run_id}`, {steps:,} steps, "
             f"{run.meta['wall_time_s']:.0f} s wall): {bar.value} on the first task by step: {points}.", "",
             f"Bar: {bar.source}, i.e. {bar.threshold:.2f}.", "",
             "| scale | first window | last-fifth score | passes the paper's bar | share of the paper window's gain |",
             "|---|---|---|---|---|"]
    lines += [f"| {r.scale:g} | {r.window:,} | {r.score:.2f} | {'yes' if r.passes else 'no'} | "
              f"{'–' if pd.isna(r.relative) else f'{r.relative:.2f}'} |" for r in rows.itertuples()]
    passing = rows.loc[rows["passes"], "scale"]
    lines += ["", f"Smallest passing scale read from this run: {passing.min():g}." if len(passing) else
              f"No scale up to {rows['scale'].max():g} passes on this run."]
    return lines


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper sizing``: print the check of every sizing run found; 2 when there is none."""
    parser = argparse.ArgumentParser(prog="python -m curiosity_paper sizing", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", action="append", default=None,
                        help=f"results folder(s) to read (repeatable; default: {paths.shipped_results_dir()} "
                             f"and {paths.results_dir()})")
    args = parser.parse_args(argv)
    folders = args.results or [str(paths.shipped_results_dir()), str(paths.results_dir())]
    try:
        for folder in args.results or []:  # a given folder must exist (the defaults may not: nothing trained yet)
            check_results_folder(folder)
        runs = [r for folder in folders for r in sizing_runs(ResultsStore(folder))]
        if not runs:
            parser.exit(2, f"error: no finished sizing run (setting {SETTING}) in {', '.join(folders)}; train them "
                           "with `python -m curiosity_paper campaign` (the campaign's first entries)\n")
        # Described before anything is printed: a corrupt run is one error line, not a traceback after a part.
        text = ["\n".join(describe(run)) + "\n" for run in sorted(runs, key=lambda r: (r.meta["env"], r.run_id))]
    except (ValueError, FileNotFoundError) as err:  # CorruptResultsError is a ValueError
        parser.exit(2, f"error: {err}\n")
    print("\n".join(text))
    return 0

