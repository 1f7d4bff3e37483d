"""``paper/REPRODUCTION.md``: our numbers beside the paper's, with intervals and a verdict per claim.

``python -m curiosity_paper report --profile quick --seeds 0-2`` reads the runs that exist (the shipped
``paper/results/`` and the local ``results/``; it never trains), evaluates the paper's claims about
Pendulum (issue 6, claims a-g below) on them, sets Tables 5 and 8 beside the paper's Appendix C
numbers with 95 % bootstrap intervals over seeds, and lists the deviations of ``paper/DEVIATIONS.md``.

A verdict is ``holds`` when the claimed ordering is there and the 95 % intervals of the compared
buffers do not overlap, ``does not hold`` when the ordering is reversed with separated intervals or a
claimed fact is plainly absent, and ``inconclusive`` otherwise (including too few seeds). A claim whose
runs do not exist yet is ``not evaluated``.

Issue 12: the report sets the verdict of each claim at each scale (``quick``, ``paper``) that has runs
side by side; (c) is tested in the paper's words, per snapshot of Figs. 10 and 18
(:func:`snapshot_share_verdict`, :func:`combine_snapshots`; the recency table is a labelled extra); (f)
fails on any HRBTS detection on any seed (:func:`detection_verdict`) and tests "do not beat FIFO or MTR"
against each baseline on its own (:func:`beats_table`); (g) reads the detector controls
``prolonged_stationary`` and ``prolonged_shifted`` (:func:`control_verdict`). Phase verdicts use the
whole-window mean (Tables 5-9 as printed), with the late-phase statistic (``stat="end"``) beside it.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_paper.labels import buffer_label
from curiosity_paper.reproduce import (
    DEFAULT_SEEDS,
    FIGURES_DIR,
    LOCAL_RESULTS_DIR,
    REPO_DIR,
    ArtifactContext,
    open_artifact,
    parse_seed_list,
    shipped_results_dir,
)
from curiosity_paper.views import (
    read_reported,
    scaled_detection_window,
    scaled_snapshot_times,
    synthetic_composition,
    task_labels,
)
from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.algos.detector import detect
from curiosity_replay.analysis import metrics
from curiosity_replay.analysis.stats import N_RESAMPLES, bootstrap_mean_ci, stratified_bootstrap_ci
from curiosity_replay.experiments.config import RunConfig, load_config, paper_dir
from curiosity_replay.experiments.results import ResultsStore, atomic_write_bytes, git_commit
from curiosity_replay.experiments.runner import RunSpec
from curiosity_replay.tasks.schedules import CAPTION_SNAPSHOT_TIMES

HOLDS, FAILS, UNCLEAR, NOT_RUN = "holds", "does not hold", "inconclusive", "not evaluated"
MIN_SEEDS = 2  # a verdict other than inconclusive needs an interval, so at least 2 seeds per buffer
PAPER_BUFFERS_ORDER = PAPER_BUFFERS  # the paper's five, in its order (curiosity_replay.algos.buffers)
PROFILE_NOTES = {
    "quick": ("For Pendulum: T, every change point, N and k at 0.3 of the paper's; 1 curiosity network; 3 "
              "evaluation episodes every 1 500 steps. Each task is therefore learned for fewer updates than in "
              "the paper, which lowers every return; the claims are about orderings between buffers and "
              "shares of the buffer, which the scaling keeps."),
    "smoke": "Smoke runs are 1 200 steps long: their numbers test the pipeline and mean nothing.",
    "paper": "The paper profile is Appendix B as printed, with the decisions of SPEC §2.",
}


@dataclass
class Claim:
    """One claim of the paper, its verdict and the evidence (a Markdown table and sentences)."""

    key: str
    text: str
    verdict: str = NOT_RUN
    evidence: list[str] = field(default_factory=list)
    #: The buffers whose seed count decides whether the verdict needs more seeds (None: all of the setting's).
    gated_by: tuple[str, ...] | None = None
    #: The runs the verdict rests on (for the seed gate of :func:`gate_on_seeds`).
    runs: list[SettingRuns] = field(default_factory=list)
    #: A verdict from counts (detections), not estimates: one seed decides it, no interval needed.
    count_based: bool = False


def ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """Mean over seeds and its 95 % percentile-bootstrap interval (degenerate for one seed).

    :func:`curiosity_replay.analysis.stats.bootstrap_mean_ci` with its defaults
    (:data:`~curiosity_replay.analysis.stats.N_RESAMPLES` resamples, seed 0): the figures' bands over the
    same seeds are the same numbers.
    """
    return bootstrap_mean_ci(np.asarray(values, float))


def fmt_ci(m: float, lo: float, hi: float, digits: int = 1) -> str:
    return f"{m:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def best_is_separated(stats: dict[str, tuple[float, float, float]], best: str, higher: bool = True) -> str:
    """Verdict for "``best`` has the highest (``higher``) or lowest value": holds when it is first and
    its interval is clear of every other buffer's, does not hold when another buffer is better with a
    clear interval, inconclusive otherwise."""
    sign = 1 if higher else -1
    others = {b: s for b, s in stats.items() if b != best}
    if best not in stats or not others:
        return NOT_RUN
    m, lo, hi = stats[best]
    top = max(stats, key=lambda b: sign * stats[b][0])
    if top == best:
        clear = all((lo > o_hi) if higher else (hi < o_lo) for _, o_lo, o_hi in others.values())
        return HOLDS if clear else UNCLEAR
    t_m, t_lo, t_hi = stats[top]
    beaten = (t_lo > hi) if higher else (t_hi < lo)
    return FAILS if beaten else UNCLEAR


def in_paper_order(buffers: Iterable[str]) -> list[str]:
    """``buffers`` with the paper's five first, in its order, then any others as given."""
    given = list(buffers)
    return [b for b in PAPER_BUFFERS_ORDER if b in given] + [b for b in given if b not in PAPER_BUFFERS_ORDER]


def stats_table(stats: dict[str, tuple[float, float, float]], header: str, digits: int = 3,
                seeds: dict[str, int] | None = None) -> list[str]:
    """A buffer-per-row Markdown table of mean [95 % CI]; with ``seeds``, a column of seeds per buffer."""
    extra = " seeds |" if seeds is not None else ""
    lines = [f"| buffer | {header} (mean over seeds [95 % CI]) |{extra}", "|---|---|" + ("---|" if extra else "")]
    for b in in_paper_order(stats):
        count = f" {seeds.get(b, 0)} |" if seeds is not None else ""
        lines.append(f"| {buffer_label(b)} | {fmt_ci(*stats[b], digits=digits)} |{count}")
    return lines


# ------------------------------------------------------------------------------------------ loading
@dataclass
class SettingRuns:
    """The runs of one Pendulum setting that exist, and their tables."""

    ctx: ArtifactContext
    index: pd.DataFrame
    evals: pd.DataFrame
    comp: pd.DataFrame
    bounds: pd.DataFrame

    @property
    def cfg(self) -> RunConfig:
        return self.ctx.config

    def seeds_of(self, buffer: str) -> list[int]:
        return sorted(self.index.loc[self.index["buffer"] == buffer, "seed"].tolist())

    @property
    def seed_counts(self) -> dict[str, int]:
        """Seeds per buffer that have a run (titles state them: issue 12)."""
        return {b: int(n) for b, n in self.index.groupby("buffer", sort=False)["seed"].nunique().items()}


def load_setting(setting: str, profile: str, seeds: list[int], results: str | Path | None,
                 shipped: str | Path | None, buffers: Sequence[str] = PAPER_BUFFERS_ORDER) -> SettingRuns | None:
    """The existing runs of Pendulum ``setting`` (``None`` if there is none)."""
    kwargs: dict[str, Any] = {}
    if results is not None:
        kwargs["results"] = results
    ctx = open_artifact(f"report_{setting}", env="pendulum", setting=setting, profile=profile, seeds=seeds,
                        buffers=list(buffers), shipped=shipped, **kwargs)
    try:
        index = ctx.ensure_runs(missing="skip", progress=False)
    except RuntimeError:
        return None
    return SettingRuns(ctx, index, ctx.table("eval"), ctx.table("composition"), ctx.table("boundaries"))


# ------------------------------------------------------------------------------------- the claims
def _lacks(runs: SettingRuns | None, needed: Sequence[str], claim: Claim) -> bool:
    """True (and the claim says why) when a buffer the claim compares has no run: no verdict then."""
    if runs is None:
        return True
    absent = [b for b in needed if b not in set(runs.index["buffer"])]
    if absent:
        claim.evidence.append(f"Not evaluated: no runs yet of {', '.join(buffer_label(b) for b in absent)}.")
    return bool(absent)


def _per_seed(frame: pd.DataFrame, value: str) -> dict[str, np.ndarray]:
    return {b: g.sort_values("seed")[value].to_numpy(float) for b, g in frame.groupby("buffer", sort=False)}


def _snapshot_evenness(runs: SettingRuns, step: int) -> dict[str, tuple[float, float, float]]:
    cps = list(zip(runs.cfg.schedule.change_points, _segment_tasks(runs.cfg), strict=True))
    even = metrics.evenness_table(runs.comp, cps, view="non_fifo")
    at = even[even["step"] == step]
    return {b: ci(v) for b, v in _per_seed(at, "evenness").items()}


def _segment_tasks(cfg: RunConfig) -> list[int]:
    """Task id of every segment of a piecewise (prolonged / frequent) schedule."""
    return list(cfg.schedule.segment_tasks)  # type: ignore[attr-defined]


def claim_a(pro: SettingRuns | None) -> Claim:
    c = Claim("a", "In the prolonged setting HRBTS keeps the most even buffer composition.")
    if pro is None or _lacks(pro, PAPER_BUFFERS_ORDER, c):
        return c
    T = pro.cfg.total_steps
    stats = _snapshot_evenness(pro, T)
    c.verdict = best_is_separated(stats, "hrbts")
    c.runs.append(pro)
    c.evidence += [f"Evenness E = −Σ p ln p / ln K of the non-FIFO part at s = T = {T} (SPEC §7 item 6; 1 = "
                   "every task seen so far holds the same share):", "",
                   *stats_table(stats, "E at T", seeds=pro.seed_counts)]
    second = pro.cfg.schedule.change_points[-1]  # Fig. 10's middle snapshot: the end of the dominant task
    mid = _snapshot_evenness(pro, second)
    if mid:
        c.evidence += ["", f"The same at s = {second}, the end of the dominant task (two tasks seen):", "",
                       *stats_table(mid, f"E at {second}", seeds=pro.seed_counts)]
    return c


def claim_b(pro: SettingRuns | None) -> Claim:
    c = Claim("b", "HRB's composition is proportional to the time spent on each task.")
    if pro is None or _lacks(pro, ["hrb"], c):
        return c
    cfg, T = pro.cfg, pro.cfg.total_steps
    # The reservoir has been offered the first T - C_f transitions, each kept with the same probability.
    offered = cfg.schedule.task_ids(np.arange(T - cfg.front_size))
    expected = np.bincount(offered, minlength=3) / len(offered)
    shares = metrics.composition_shares(pro.comp[pro.comp["buffer"] == "hrb"], view="non_fifo", tasks=[0, 1, 2])
    at = shares[shares["step"] == T]
    rows, worst = [], 0.0
    for task in range(3):
        m, lo, hi = ci(at.loc[at["task"] == task, "share"])
        worst = max(worst, abs(m - expected[task]))
        rows.append(f"| {task_labels(cfg)[task]} | {expected[task]:.3f} | {fmt_ci(m, lo, hi, 3)} |")
    c.verdict = HOLDS if worst < 0.03 else (FAILS if worst > 0.08 else UNCLEAR)
    c.runs.append(pro)
    c.gated_by = ("hrb",)
    c.evidence += [f"HRB seeds: {len(pro.seeds_of('hrb'))}.", ""]
    c.evidence += [f"Non-FIFO shares of HRB at s = T = {T} against the share of time each task had among the "
                   f"{len(offered)} transitions offered to its reservoir (largest gap {worst:.3f}; holds below "
                   "0.03):", "", "| task | time share | HRB share |", "|---|---|---|", *rows]
    return c


CLAIM_C = ("Among the buffers that keep old data (all but FIFO), MTR holds the largest share of the most "
           "exposed task (l = 1.4) at the paper's snapshot times (Figs. 10 and 18).")


def snapshot_share_verdict(stats: dict[str, tuple[float, float, float]]) -> str:
    """Verdict at one snapshot: MTR's share of the task is the largest, its interval clear of the others."""
    return best_is_separated(stats, "mtr", higher=True)


def combine_snapshots(verdicts: Sequence[str]) -> str:
    """The claim is made for every snapshot: it holds when it holds at each, and fails when it fails at one."""
    if not verdicts:
        return NOT_RUN
    if FAILS in verdicts:
        return FAILS
    return HOLDS if all(v == HOLDS for v in verdicts) else UNCLEAR


def _task_shares(runs: SettingRuns, task: int, step: int) -> dict[str, tuple[float, float, float]]:
    """Per buffer but FIFO: share of ``task`` in the non-FIFO part (MTR whole, as Figs. 10/18) at ``step``."""
    comp = runs.comp[runs.comp["buffer"] != "fifo"]
    shares = metrics.composition_shares(comp, view="non_fifo", tasks=list(range(len(runs.cfg.test_values))))
    at = shares[(shares["step"] == step) & (shares["task"] == task)]
    return {b: ci(v) for b, v in _per_seed(at, "share").items()}


def _caption_times(cfg: RunConfig) -> list[int]:
    return scaled_snapshot_times(cfg, CAPTION_SNAPSHOT_TIMES.get((cfg.env, cfg.setting, cfg.schedule_variant), ()))


def _claim_c_setting(runs: SettingRuns, setting: str, figure: str) -> tuple[list[str], list[str]]:
    """(per-snapshot verdicts, evidence lines) of claim (c) on one setting."""
    cfg = runs.cfg
    task = cfg.schedule.dominant_task
    first_seen = min(a for (a, _), t in zip(cfg.schedule.windows, _segment_tasks(cfg), strict=True) if t == task)
    label = task_labels(cfg)[task]
    rows = [f"| s | {' | '.join(buffer_label(b) for b in PAPER_BUFFERS_ORDER[1:])} | verdict at s |",
            "|---|" + "---|" * (len(PAPER_BUFFERS_ORDER) - 1) + "---|"]
    verdicts = []
    for step in _caption_times(cfg):
        stats = _task_shares(runs, task, step)
        if step <= first_seen:
            v = f"not counted: {label} not yet seen"
        else:
            v = snapshot_share_verdict(stats)
            verdicts.append(v)
        cells = [fmt_ci(*stats[b], digits=3) if b in stats else "–" for b in PAPER_BUFFERS_ORDER[1:]]
        rows.append(f"| {step} | {' | '.join(cells)} | {v} |")
    seeds = ", ".join(f"{buffer_label(b)} {n}" for b, n in runs.seed_counts.items() if b != "fifo")
    return verdicts, [f"{setting.capitalize()} ({figure}'s snapshot times, scaled by the profile): share of {label} "
                      f"in the non-FIFO part (MTR whole), mean over seeds [95 % CI] (seeds: {seeds}):", "", *rows]


def claim_c(pro: SettingRuns | None, freq: SettingRuns | None = None) -> Claim:
    c = Claim("c", CLAIM_C)
    verdicts: list[str] = []
    for runs, setting, figure in ((pro, "prolonged", "Fig. 10"), (freq, "frequent", "Fig. 18")):
        if runs is None:
            c.evidence += [f"{setting.capitalize()}: no runs yet.", ""]
            continue
        if _lacks(runs, PAPER_BUFFERS_ORDER[1:], c):
            continue
        v, lines = _claim_c_setting(runs, setting, figure)
        verdicts += v
        c.runs.append(runs)
        c.evidence += [*lines, ""]
    c.gated_by = PAPER_BUFFERS_ORDER[1:]
    c.verdict = combine_snapshots(verdicts)
    c.evidence.append("Rule: at each snapshot after the task is first seen, MTR's share is the largest with its "
                      "interval clear of every other buffer's (holds), another buffer's is clearly larger (does "
                      "not hold), or neither; the claim holds when it holds at every snapshot and fails when it "
                      "fails at one.")
    if pro is not None and not _lacks(pro, PAPER_BUFFERS_ORDER[1:], Claim("", "")):
        c.evidence += ["", *recency_extra(pro)]
    return c


def recency_extra(pro: SettingRuns) -> list[str]:
    """Extra, not the paper's claim: the mean age of each buffer's transitions at T (lower = more recent)."""
    T = pro.cfg.total_steps
    comp = pro.comp[(pro.comp["step"] == T) & (pro.comp["buffer"] != "fifo")]
    weighted = comp.assign(w=comp["count"] * comp["mean_step"])
    ages = weighted.groupby(["buffer", "seed"], as_index=False)[["w", "count"]].sum()
    ages["age"] = T - ages["w"] / ages["count"]
    stats = {b: ci(v) for b, v in _per_seed(ages, "age").items()}
    order = best_is_separated(stats, "mtr", higher=False)
    return [f"Extra (recency, not the paper's words): mean age (T − mean `step`) of the whole buffer's "
            f"transitions at s = T = {T} in the prolonged setting, in env steps (lower = more recent; MTR the "
            f"most recent: {order}):", "", *stats_table(stats, "mean age", digits=0, seeds=pro.seed_counts)]


PHASE_STATS = ("mean", "end")


def _phase_per_seed(runs: SettingRuns, phase: int, eval_task: int, stat: str = "mean") -> dict[str, np.ndarray]:
    """Per buffer, the seeds' phase statistics (:func:`_phase_frame`), in seed order."""
    return _per_seed(_phase_frame(runs, phase, eval_task, stat), "return")


def _phase_frame(runs: SettingRuns, phase: int, eval_task: int, stat: str = "mean") -> pd.DataFrame:
    """Per-seed phase statistic (SPEC §2 v) of ``phase`` (1-based) on ``eval_task`` (0-based): columns
    buffer, seed, return; one row per run.

    ``stat="mean"``: the mean over every evaluation in [start, end) (the whole-window mean, Tables 5-9 and
    the verdicts); ``"end"``: the last evaluation at or before ``end`` (the late-phase statistic,
    :func:`curiosity_replay.analysis.metrics.phase_table`), what the task reached by the end of its window.
    """
    if stat not in PHASE_STATS:
        raise ValueError(f"stat must be one of {PHASE_STATS}; got {stat!r}")
    start, end, _ = runs.cfg.schedule.phases[phase - 1]
    curve = metrics.eval_curve(runs.evals)
    curve = curve[curve["eval_task"] == eval_task]
    if stat == "mean":
        inside = curve[(curve["step"] >= start) & (curve["step"] < end)]
        per = inside.groupby(["buffer", "seed"], as_index=False)["return"].mean()
    else:
        per = curve[curve["step"] <= end].sort_values("step").groupby(["buffer", "seed"], as_index=False).last()
    return per[["buffer", "seed", "return"]]


def _both_stats_evidence(runs: SettingRuns, phase: int, eval_task: int, what: str) -> tuple[dict, list[str]]:
    """(whole-window stats, evidence) of one phase × test task: the mean the verdict uses, then the
    late-phase statistic beside it, each with the seeds per buffer."""
    frame = _phase_frame(runs, phase, eval_task)
    whole = {b: ci(v) for b, v in _per_seed(frame, "return").items()}
    late = {b: ci(v) for b, v in _phase_per_seed(runs, phase, eval_task, "end").items()}
    n = runs.seed_counts
    lines = ["| buffer | whole-window mean [95 % CI] (the verdict's) | whole-window mean per seed | "
             "late-phase `end` [95 % CI] | seeds |", "|---|---|---|---|---|"]
    for b in [b for b in PAPER_BUFFERS_ORDER if b in whole]:
        lines.append(f"| {buffer_label(b)} | {fmt_ci(*whole[b])} | {_by_seed(frame[frame['buffer'] == b])} | "
                     f"{fmt_ci(*late[b])} | {n.get(b, 0)} |")
    end_verdict = best_is_separated(late, what)
    return whole, [*lines, "", f"On the late-phase statistic the same rule would read: {end_verdict}."]


def _by_seed(frame: pd.DataFrame) -> str:
    """``"seed 0: -301.2, seed 1: -313.6"``: one buffer's per-seed values (columns seed, return), so a
    reader sees whether one seed alone widens an interval."""
    return ", ".join(f"seed {int(r['seed'])}: {r['return']:.1f}" for _, r in frame.sort_values("seed").iterrows())


def claim_d(pro: SettingRuns | None) -> Claim:
    c = Claim("d", "In the prolonged setting HRBTS forgets the short initial task (l = 1.0) least by the end of "
                   "phase 2 (paper, Table 5 phase 2, l = 1.0: HRBTS −368.8 vs −791.9 to −911.9).")
    if pro is None or _lacks(pro, PAPER_BUFFERS_ORDER, c):
        return c
    stats, lines = _both_stats_evidence(pro, 2, 0, "hrbts")
    c.verdict = best_is_separated(stats, "hrbts")
    c.runs.append(pro)
    start, end, _ = pro.cfg.schedule.phases[1]
    c.evidence += [f"Evaluation return on l = 1.0 in phase 2 [{start}, {end}) (SPEC §2 v), per buffer. The verdict "
                   "uses the whole-window mean, as Table 5 prints it:", "", *lines]
    return c


def claim_e(freq: SettingRuns | None) -> Claim:
    c = Claim("e", "In the frequent setting HCB keeps the most even composition and remembers l = 1.0 best.")
    if freq is None or _lacks(freq, PAPER_BUFFERS_ORDER, c):
        return c
    T = freq.cfg.total_steps
    even = _snapshot_evenness(freq, T)
    ret, lines = _both_stats_evidence(freq, 3, 0, "hcb")
    v1, v2 = best_is_separated(even, "hcb"), best_is_separated(ret, "hcb")
    c.verdict = HOLDS if v1 == v2 == HOLDS else (FAILS if FAILS in (v1, v2) else UNCLEAR)
    c.runs.append(freq)
    start, end, _ = freq.cfg.schedule.phases[2]
    c.evidence += [f"Evenness of the non-FIFO part at s = T = {T} ({v1}):", "",
                   *stats_table(even, "E at T", seeds=freq.seed_counts), "",
                   f"Return on l = 1.0 in Table 8's phase 3 [{start}, {end}) ({v2}; the verdict uses the "
                   "whole-window mean, as Table 8 prints it):", "", *lines]
    return c


CURIOUS_BUFFERS, BASELINES = ("hrbts", "hcb"), ("fifo", "mtr")


def detection_verdict(per_seed: Mapping[int, int]) -> str:
    """First half of (f), "detects no task boundaries": a count, so one detection on one seed refutes it.

    Holds when HRBTS detects nothing on each of at least :data:`MIN_SEEDS` seeds; inconclusive with fewer.
    """
    if any(n > 0 for n in per_seed.values()):
        return FAILS
    return HOLDS if len(per_seed) >= MIN_SEEDS else (UNCLEAR if per_seed else NOT_RUN)


def beats_table(stats: Mapping[str, tuple[float, float, float]]) -> dict[tuple[str, str], bool]:
    """(curiosity buffer, baseline) -> the curiosity buffer beats that baseline on its own: the lower end of
    its interval lies above the upper end of the baseline's (each baseline tested separately)."""
    return {(cb, base): stats[cb][1] > stats[base][2]
            for cb in CURIOUS_BUFFERS if cb in stats for base in BASELINES if base in stats}


def returns_verdict(beats: Mapping[tuple[str, str], bool]) -> str:
    """Second half of (f), "do not beat FIFO or MTR": fails when a curiosity buffer beats either one."""
    if not beats:
        return NOT_RUN
    return FAILS if any(beats.values()) else HOLDS


def combine_halves(first: str, second: str) -> str:
    """A conjunction: fails when either half fails, holds when both hold, else inconclusive."""
    if FAILS in (first, second):
        return FAILS
    if first == second and first in (HOLDS, NOT_RUN):
        return first
    return UNCLEAR


def claim_f(sine: SettingRuns | None) -> Claim:
    c = Claim("f", "In the sine setting the curiosity-based buffers detect no task boundaries and do not beat "
                   "FIFO or MTR.")
    if sine is None or _lacks(sine, PAPER_BUFFERS_ORDER, c):
        return c
    c.runs.append(sine)
    bounds = sine.bounds[sine.bounds["buffer"] == "hrbts"] if len(sine.bounds) else sine.bounds
    det_per_seed = {s: int((bounds["seed"] == s).sum()) if len(bounds) else 0 for s in sine.seeds_of("hrbts")}
    curve = metrics.eval_curve(sine.evals)
    last = sorted(curve["step"].unique())[-3:]
    final = curve[curve["step"].isin(last)].groupby(["buffer", "seed"], as_index=False)["return"].mean()
    stats = {b: ci(v) for b, v in _per_seed(final, "return").items()}
    beats = beats_table(stats)
    first, second = detection_verdict(det_per_seed), returns_verdict(beats)
    c.verdict = combine_halves(first, second)
    # A refutation by a count needs no interval: one seed with a detection suffices.
    c.count_based = first == FAILS
    per_seed = ", ".join(f"seed {s}: {n}" for s, n in det_per_seed.items())
    rows = ["| curiosity buffer | vs FIFO | vs MTR |", "|---|---|---|"]
    for cb in CURIOUS_BUFFERS:
        cells = [("beats" if beats[(cb, b)] else "does not beat") if (cb, b) in beats else "–" for b in BASELINES]
        rows.append(f"| {buffer_label(cb)} | {' | '.join(cells)} |")
    c.evidence += [f"First half, no detections ({first}; it fails if HRBTS detects any boundary on any seed): "
                   f"boundaries detected by HRBTS per seed: {per_seed} ({sum(det_per_seed.values())} in all over "
                   f"{len(det_per_seed)} seeds).", "",
                   f"Second half, no gain over FIFO or MTR ({second}; each baseline on its own: a curiosity "
                   "buffer beats it when the lower end of its interval lies above the upper end of the "
                   "baseline's). Final performance: mean return over the three test tasks and the last 3 "
                   f"evaluations (steps {', '.join(map(str, last))}):", "",
                   *stats_table(stats, "final mean return", digits=1, seeds=sine.seed_counts), "", *rows]
    if sine.ctx is not None and any(det_per_seed.values()):
        c.evidence += ["", *sine_detection_checks(sine)]
    return c


def sine_detection_checks(sine: SettingRuns) -> list[str]:
    """What lies behind HRBTS's sine detections (the checks against a bug behind claim (f)).

    Per HRBTS run, from its recorded detector trace (the curiosity of every transition offered to the
    long-term part): each detection with the task value l there, the quiet count K it fired on and the
    window's σ (SPEC §3.7: a candidate is σ + δ > 1/m); whether the offline detector
    (:func:`curiosity_replay.algos.detector.detect`, an independent implementation) finds the same boundaries on
    the same stream; and what it finds there with the paper's unscaled k, since the profile scales k with
    time while the curiosity spikes that trigger a detection are not stretched by it.
    """
    cfg = sine.cfg
    det = cfg.detector
    paper_k = load_config(cfg.env, cfg.setting, "paper").detector.k
    trace = sine.ctx.table("detector", buffers=["hrbts"])
    rows = ["| seed | detection (offer index) | l there | K before | window σ | offline, same k | "
            f"offline, paper's k = {paper_k} |", "|---|---|---|---|---|---|---|"]
    agree = True
    for seed, tr in trace.groupby("seed", sort=True):
        tr = tr.sort_values("index")
        values = tr["value"].to_numpy(float)
        recorded = np.flatnonzero(tr["boundary"].to_numpy(bool))
        offline = detect(values, det.n, det.k, det.m)
        agree &= np.array_equal(offline, recorded)
        with_paper_k = detect(values, det.n, paper_k, det.m)
        quiet = tr["quiet_count"].to_numpy()
        std = tr["std"].to_numpy(float)
        env_time = tr["env_time"].to_numpy()
        cells = [(f"{i}", f"{cfg.schedule.value(int(env_time[i])):.2f}", f"{quiet[i - 1]}", f"{std[i]:.3f}")
                 for i in recorded] or [("none", "–", "–", "–")]
        for j, cell in enumerate(cells):
            same = (", ".join(map(str, offline)) or "none") if j == 0 else ""
            paper = (", ".join(map(str, with_paper_k)) or "none") if j == 0 else ""
            rows.append(f"| {seed if j == 0 else ''} | {' | '.join(cell)} | {same} | {paper} |")
    return [f"Detector traces of the HRBTS runs (n = {det.n}, k = {det.k}, m = {det.m}: a detection is a "
            f"value whose window has σ > 1/m = {1 / det.m:.3f} after more than k quiet values). The offline "
            "detector, an independent implementation, "
            + ("finds exactly the recorded boundaries on every run's stream, so the detections are what the "
               "specified rule gives on that signal, not a bug in the streaming detector."
               if agree else "does NOT reproduce the recorded boundaries on some run: suspect the streaming "
                             "detector or the trace.")
            + " The last column replays the same stream with the paper's k. The profile scales k by the time "
              "scale, but not the curiosity spikes that trigger a detection, so here a spike can fire after a "
              "quiet stretch too short to fire in the paper (a replay, not a paper-profile run: with the "
              "paper's T the stream itself would differ).",
            "", *rows]


CONTROL_SETTINGS_G = ("prolonged_stationary", "prolonged_shifted")
#: A stationary stream with at least this many false detections per 100 000 steps makes a prolonged
#: "holds" inconclusive: the true-boundary rate of the prolonged setting is 2 per 150 000 steps (1.3).
FALSE_RATE_LIMIT = 1.0
SWEEP_COMMAND = ("python -m curiosity_replay sweep --env pendulum --setting {setting} --buffers hrbts --seeds 0 "
                 "--profile {profile} --workers 1 --results results --checkpoint-every 10000")


@dataclass
class ControlRuns:
    """The HRBTS runs of one detector control (issue 12) that exist: config, seeds, run ids, boundaries."""

    setting: str
    cfg: RunConfig
    seeds: list[int]
    run_ids: list[str]
    bounds: pd.DataFrame  # columns seed, step (one row per detection)


def load_control(setting: str, profile: str, seeds: Sequence[int], results: str | Path | None,
                 shipped: str | Path | None) -> ControlRuns | None:
    """The finished HRBTS runs of control ``setting`` at ``profile`` in the stores (``None`` if none)."""
    def where(p: str | Path | None, default: Path) -> Path:
        return default if p is None else (Path(p) if Path(p).is_absolute() else REPO_DIR / p)

    stores = [ResultsStore(where(shipped, shipped_results_dir())), ResultsStore(where(results, LOCAL_RESULTS_DIR))]
    found, rids, frames = [], [], []
    for seed in seeds:
        rid = RunSpec("pendulum", setting, "hrbts", int(seed), profile).run_id()
        store = next((st for st in stores if st.is_complete(rid)), None)
        if store is None:
            continue
        run = store.load(rid)
        found.append(int(seed))
        rids.append(rid)
        if "boundaries" in run.tables:
            frames.append(run.table("boundaries")[["step"]].assign(seed=int(seed)))
    if not found:
        return None
    bounds = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=["step", "seed"])
    return ControlRuns(setting, load_config("pendulum", setting, profile), found, rids, bounds)


def false_detection_rates(ctrl: ControlRuns) -> dict[int, float]:
    """Per seed: detections on the stationary stream per 100 000 env steps (every one is false)."""
    T = ctrl.cfg.total_steps
    return {s: int((ctrl.bounds["seed"] == s).sum()) * 100_000 / T for s in ctrl.seeds}


def follows_shift(ctrl: ControlRuns, original_change_points: Sequence[int], window: int) -> dict[int, bool]:
    """Per seed: the detections follow the moved change point: every true change point of the shifted
    stream is matched within [g, g + window) and none falls in the window of the original first change
    point (where nothing changes any more)."""
    moved = [g for g in ctrl.cfg.schedule.change_points[1:] if g not in original_change_points]
    old = [g for g in original_change_points[1:] if g not in ctrl.cfg.schedule.change_points]
    out = {}
    for seed in ctrl.seeds:
        steps = ctrl.bounds.loc[ctrl.bounds["seed"] == seed, "step"].to_numpy()
        hit = all(((steps >= g) & (steps < g + window)).any() for g in ctrl.cfg.schedule.change_points[1:])
        ghost = any(((steps >= g) & (steps < g + window)).any() for g in old)
        out[seed] = bool(hit and not ghost and moved)
    return out


def control_verdict(base: str, rates: Mapping[int, float] | None, follows: Mapping[int, bool] | None) -> str:
    """(g) with its controls: a shifted stream whose detections do not follow the moved change point
    refutes the claim (the prolonged detections were not caused by the change); false detections on
    the stationary stream at :data:`FALSE_RATE_LIMIT` per 100 000 steps or more leave a "holds"
    inconclusive. A control with no runs changes nothing (the report says so)."""
    if follows and not all(follows.values()):
        return FAILS
    if base == HOLDS and rates and max(rates.values()) >= FALSE_RATE_LIMIT:
        return UNCLEAR
    return base


def claim_g(pro: SettingRuns | None, controls: Mapping[str, ControlRuns | None] | None = None) -> Claim:
    c = Claim("g", "The detector finds the true boundaries in the prolonged setting.")
    if pro is None or _lacks(pro, ["hrbts"], c):
        return c
    c.runs.append(pro)
    c.gated_by = ("hrbts",)
    cfg = pro.cfg
    window = scaled_detection_window(cfg)
    runs = pro.index.loc[pro.index["buffer"] == "hrbts", ["buffer", "seed"]]
    bounds = pro.bounds[pro.bounds["buffer"] == "hrbts"] if len(pro.bounds) else pro.bounds
    table = metrics.detection_table(bounds, cfg.schedule.change_points, window=window,
                                    front_capacity=cfg.front_size, runs=runs)
    recall = table["recall"].to_numpy(float)
    precision = table["precision"].to_numpy(float)
    if np.all(recall == 1) and np.all(np.nan_to_num(precision) >= 0.5):
        base = HOLDS
    elif np.nanmean(recall) < 0.5:
        base = FAILS
    else:
        base = UNCLEAR
    rows = ["| seed | detections (step of the triggering transition) | precision | recall | mean latency | "
            "decision latency (+C_f) |", "|---|---|---|---|---|---|"]
    for _, r in table.sort_values("seed").iterrows():
        steps = bounds.loc[bounds["seed"] == r["seed"], "step"].tolist() if len(bounds) else []
        rows.append(f"| {r['seed']} | {', '.join(map(str, steps)) or 'none'} | {r['precision']:.2f} | "
                    f"{r['recall']:.2f} | {r['mean_latency']:.0f} | {r.get('mean_decision_latency', np.nan):.0f} |")
    c.evidence += [f"True change points {list(cfg.schedule.change_points[1:])}; a detection matches the first one "
                   f"in [g, g + {window}) (SPEC §7 item 5, W = 10 000 paper steps scaled); HRBTS seeds: "
                   f"{len(runs)}; on the prolonged stream alone: {base}.", "", *rows, ""]
    rates, follows, lines = _control_evidence(cfg, window, controls or {})
    c.verdict = control_verdict(base, rates, follows)
    c.evidence += lines
    return c


def _seed_count(n: int) -> str:
    """``"1 seed"``, ``"3 seeds"``, ``"0 seeds"``."""
    return f"{n} seed{'' if n == 1 else 's'}"


def _control_evidence(cfg: RunConfig, window: int, controls: Mapping[str, ControlRuns | None]
                      ) -> tuple[dict[int, float] | None, dict[int, bool] | None, list[str]]:
    lines = ["Controls (issue 12; HRBTS, same profile): `prolonged_stationary` is the prolonged stream with no "
             "change (l = 1.0 for the whole T, so every detection is false) and `prolonged_shifted` moves the "
             "first change point from 20 000 to 60 000 paper steps (the second stays at 120 000), so the first "
             "detection must move with it. Rule: a shifted run whose detections miss a true change point or "
             "fire in the window of the old one refutes the claim; a stationary false-detection rate of "
             f"{FALSE_RATE_LIMIT:g} per 100 000 steps or more leaves a prolonged \"holds\" inconclusive.", ""]
    rates = follows = None
    for setting in CONTROL_SETTINGS_G:
        ctrl = controls.get(setting)
        if ctrl is None:
            command = SWEEP_COMMAND.format(setting=setting, profile=cfg.profile)
            lines += [f"- `{setting}`: no runs yet. Run: `{command}`"]
            continue
        per_seed = {s: ctrl.bounds.loc[ctrl.bounds["seed"] == s, "step"].tolist() for s in ctrl.seeds}
        det = "; ".join(f"seed {s}: {', '.join(map(str, v)) or 'none'}" for s, v in per_seed.items())
        if setting == "prolonged_stationary":
            rates = false_detection_rates(ctrl)
            lines += [f"- `{setting}` (T = {ctrl.cfg.total_steps}, {_seed_count(len(ctrl.seeds))}; detections {det}): "
                      "false detections per 100 000 steps: "
                      + ", ".join(f"seed {s}: {r:.2f}" for s, r in rates.items()) + "."]
        else:
            follows = follows_shift(ctrl, cfg.schedule.change_points, window)
            lines += [f"- `{setting}` (true change points {list(ctrl.cfg.schedule.change_points[1:])}, "
                      f"{_seed_count(len(ctrl.seeds))}; detections {det}): the detections follow the moved change "
                      "point: " + ", ".join(f"seed {s}: {'yes' if f else 'no'}" for s, f in follows.items()) + "."]
    return rates, follows, lines


# ----------------------------------------------------------------------------- beyond the paper
def beyond_paper_table(runs: SettingRuns) -> list[str]:
    """SPEC §7's results table on raw returns: final performance (IQM over seeds × tasks of the
    smoothed return at T, stratified bootstrap CI), area under the curve, forgetting of the initial
    task and mean forgetting (piecewise schedules), and evenness of the non-FIFO part at T."""
    cfg, T = runs.cfg, runs.cfg.total_steps
    curve = metrics.eval_curve(runs.evals)
    smooth = metrics.smoothed(curve)
    at_t = smooth[smooth["step"] == T]
    sched = cfg.schedule
    exposures: dict[int, list[tuple[int, int]]] = {}
    if sched.change_points:
        for window, task in zip(sched.windows, _segment_tasks(cfg), strict=True):
            exposures.setdefault(task, []).append(window)
    forget = metrics.forgetting(runs.evals, exposures, T) if exposures else pd.DataFrame()
    even = (metrics.evenness_table(runs.comp, list(zip(sched.change_points, _segment_tasks(cfg), strict=True)))
            if sched.change_points else pd.DataFrame())
    head = ["| buffer | seeds | final IQM [CI] | AUC [CI] |"]
    if len(forget):
        head[0] += " forgetting of l = 1.0 [CI] | mean forgetting |"
    if len(even):
        head[0] += " evenness at T |"
    lines = [head[0], "|" + "---|" * (head[0].count("|") - 1)]
    for b in [b for b in PAPER_BUFFERS_ORDER if b in set(curve["buffer"])]:
        X = at_t[at_t["buffer"] == b].pivot_table(index="seed", columns="eval_task", values="smoothed").to_numpy()
        iqm = stratified_bootstrap_ci(X, seed=0)
        auc = curve[curve["buffer"] == b].groupby("seed")["return"].mean().to_numpy()
        row = f"| {buffer_label(b)} | {runs.seed_counts.get(b, 0)} | {fmt_ci(*iqm)} | {fmt_ci(*ci(auc))} |"
        if len(forget):
            fb = forget[forget["buffer"] == b]
            f0 = fb.loc[fb["eval_task"] == 0, "forgetting"].to_numpy()
            row += f" {fmt_ci(*ci(f0)) if len(f0) else '–'} | {fb['forgetting'].mean():.1f} |"
        if len(even):
            eb = even[(even["buffer"] == b) & (even["step"] == T)]["evenness"]
            row += f" {eb.mean():.3f} |"
        lines.append(row)
    return ["Raw returns (SPEC §7's normalised scores need single-task reference runs, not made yet). Final: "
            "the return smoothed over the last 3 evaluations at T, IQM over seeds × test tasks with a "
            "stratified bootstrap CI. AUC: the mean return over every evaluation and test task. Forgetting: "
            "smoothed return at the end of the task's last window minus at T (positive = forgotten).", "",
            *lines]


# ------------------------------------------------------------------------------------ bug checks
def consistency_checks(loaded: dict[str, SettingRuns | None]) -> list[str]:
    """What rules out a bug in the buffers or the runner behind a verdict: the policy-free buffers'
    composition in the runs against the same buffer fed the schedule's task sequence with no learner
    (:func:`curiosity_paper.views.synthetic_composition`), and the ``oracle`` reference (HRBTS told the
    true boundaries) beside HRBTS's evenness."""
    lines = ["| setting | buffer | run shares at T (mean over seeds) | no-learner shares at T | largest gap |",
             "|---|---|---|---|---|"]
    notes = []
    for setting, runs in loaded.items():
        if runs is None:
            continue
        T = runs.cfg.total_steps
        for b in ("fifo", "hrb", "mtr"):
            sub = runs.comp[runs.comp["buffer"] == b]
            if sub.empty:
                continue
            shares = metrics.composition_shares(sub, view="non_fifo", tasks=[0, 1, 2])
            ours = shares[shares["step"] == T].groupby("task")["share"].mean().reindex(range(3), fill_value=0.0)
            ref = synthetic_composition(runs.cfg, b).query("step == @T").set_index("task")["share"]
            ref = ref.reindex(range(3), fill_value=0.0)
            gap = float((ours - ref).abs().max())
            lines.append(f"| {setting} | {buffer_label(b)} ({_seed_count(runs.seed_counts.get(b, 0))}) | "
                         f"{', '.join(f'{v:.3f}' for v in ours)} | "
                         f"{', '.join(f'{v:.3f}' for v in ref)} | {gap:.3f} |")
        if not runs.cfg.schedule.change_points:
            continue  # sine: no boundaries to tell an oracle
        oracle = synthetic_composition(runs.cfg, "oracle")
        cps = list(zip(runs.cfg.schedule.change_points, _segment_tasks(runs.cfg), strict=True))
        final = oracle[oracle["step"] == T]
        seen = sorted({t for c, t in cps if c < T})
        p = final.set_index("task")["share"].reindex(seen, fill_value=0.0).to_numpy()
        notes.append(f"- {setting}: the oracle (HRBTS told the true boundaries, no learner) reaches evenness "
                     f"{metrics.evenness(p, len(seen)):.3f} at T; HRBTS in the runs: "
                     + (fmt_ci(*_snapshot_evenness(runs, T)['hrbts'], digits=3)
                        if "hrbts" in set(runs.index["buffer"]) else "no runs") + ".")
    return ["FIFO, HRB and MTR keep transitions by the task sequence and their own random numbers only, so "
            "their composition in a run must match the same buffer fed the schedule with no learner "
            "(different random numbers: gaps of about 0.01-0.02 are sampling noise). A larger gap would "
            "point to a bug in the runner's feed.", "", *lines, "", *notes]


# ------------------------------------------------------------------------------------------ tables
def phase_table_with_ci(runs: SettingRuns, reported_file: str) -> list[str]:
    """Tables 5 / 8 as Markdown: ours as mean [95 % CI] over seeds beside the paper's mean ± std."""
    paper = read_reported(reported_file)
    labels = task_labels(runs.cfg)
    lines = []
    n = runs.seed_counts
    for phase, (start, end, task) in enumerate(runs.cfg.schedule.phases, start=1):
        lines += [f"**Phase {phase}** [{start}, {end}), learner on {labels[task]}", "",
                  "| test task | " + " | ".join(f"{buffer_label(b)} ({_seed_count(n.get(b, 0))})"
                                               for b in PAPER_BUFFERS_ORDER) + " |",
                  "|---|" + "---|" * len(PAPER_BUFFERS_ORDER)]
        for eval_task in range(3):
            per = _phase_per_seed(runs, phase, eval_task)
            late = _phase_per_seed(runs, phase, eval_task, "end")
            cells = []
            for b in PAPER_BUFFERS_ORDER:
                p = paper[(paper["phase"] == phase) & (paper["eval_task"] == eval_task + 1)
                          & (paper["buffer"] == buffer_label(b))]
                ptxt = f"{p['mean'].iloc[0]:.1f} ± {p['std'].iloc[0]:.1f}" if len(p) else "–"
                ours = fmt_ci(*ci(per[b])) if b in per else "–"
                late_txt = fmt_ci(*ci(late[b])) if b in late else "–"
                cells.append(f"{ours}<br>end {late_txt}<br>paper {ptxt}")
            lines.append(f"| {labels[eval_task]} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def deviations_summary() -> list[str]:
    path = paper_dir() / "DEVIATIONS.md"
    heads = [line.lstrip("# ").strip() for line in path.read_text().splitlines() if line.startswith("## ")]
    return [f"The runs follow `paper/DEVIATIONS.md` (sections: {'; '.join(heads)})."]


#: The scales the report sets side by side (smoke runs mean nothing and get a report of their own).
SCALES = ("quick", "paper")
SETTING_OF = dict(zip("abcdefg", ["prolonged"] * 4 + ["frequent", "sine", "prolonged"], strict=True))


def gate_on_seeds(c: Claim) -> None:
    """An interval needs two seeds: a holds / does not hold on fewer is reported as inconclusive, with what
    the verdict would read. Verdicts from counts (:attr:`Claim.count_based`) are exempt."""
    if c.verdict not in (HOLDS, FAILS) or c.count_based or not c.runs:
        return
    short: dict[str, int] = {}  # buffer -> its fewest seeds over the claim's settings, when < MIN_SEEDS
    for runs in c.runs:
        idx = runs.index if c.gated_by is None else runs.index[runs.index["buffer"].isin(c.gated_by)]
        for buffer, n in idx.groupby("buffer")["seed"].nunique().items():
            if n < MIN_SEEDS:
                short[buffer] = min(int(n), short.get(buffer, int(n)))
    if short:
        names = ", ".join(f"{buffer_label(b)} ({_seed_count(short[b])})" for b in in_paper_order(short))
        c.evidence.append(f"Fewer than {MIN_SEEDS} seeds so far for {names}: an interval over one seed is a "
                          f"point, so the verdict stays inconclusive (on these seeds the claim would read: "
                          f"{c.verdict}).")
        c.verdict = UNCLEAR


@dataclass
class ScaleReport:
    """Everything the report says about one profile: its runs, the controls and the claims."""

    profile: str
    seeds: list[int]
    loaded: dict[str, SettingRuns | None]
    controls: dict[str, ControlRuns | None]
    claims: list[Claim]

    @property
    def has_runs(self) -> bool:
        return any(r is not None for r in self.loaded.values()) or any(c is not None for c in self.controls.values())


def evaluate_scale(profile: str, seeds: list[int], results: str | Path | None = None,
                   shipped: str | Path | None = None) -> ScaleReport:
    """Load the runs of one profile that exist and evaluate claims (a)-(g) on them."""
    loaded = {s: load_setting(s, profile, seeds, results, shipped) for s in ("prolonged", "frequent", "sine")}
    controls = {s: load_control(s, profile, seeds, results, shipped) for s in CONTROL_SETTINGS_G}
    pro, freq = loaded["prolonged"], loaded["frequent"]
    claims = [claim_a(pro), claim_b(pro), claim_c(pro, freq), claim_d(pro), claim_e(freq), claim_f(loaded["sine"]),
              claim_g(pro, controls)]
    for c in claims:
        gate_on_seeds(c)
    return ScaleReport(profile, seeds, loaded, controls, claims)


def verdict_table(scales: Sequence[ScaleReport]) -> list[str]:
    """One row per claim, one column per profile (scale) that has runs."""
    lines = ["| claim | " + " | ".join(f"`{sc.profile}`" for sc in scales) + " |", "|---|" + "---|" * len(scales)]
    for i, c in enumerate(scales[0].claims):
        lines.append(f"| ({c.key}) {c.text} | " + " | ".join(f"**{sc.claims[i].verdict}**" for sc in scales) + " |")
    return lines


def _scale_sections(sc: ScaleReport) -> list[str]:
    """Tables 5 / 8, beyond-the-paper tables, bug checks and runs used, for one profile."""
    out = []
    for setting, file, name in (("prolonged", "table5_pendulum_prolonged.csv", "Table 5"),
                                ("frequent", "table8_pendulum_frequent.csv", "Table 8")):
        runs = sc.loaded[setting]
        out += [f"## {name}: Pendulum {setting}, ours beside the paper's (`{sc.profile}` profile)", ""]
        if runs is None:
            out += ["No runs yet.", ""]
            continue
        out += ["Ours: per seed the whole-window mean of the evaluation return inside the phase window (SPEC §2 "
                "v; the statistic the verdicts use) and, below it, `end`, the late-phase statistic (the last "
                "evaluation at or before the window's end); then the mean over seeds [95 % CI]. The column "
                "heads give the seeds per buffer. The paper's: mean ± std over 8 seeds, as printed.", ""]
        out += phase_table_with_ci(runs, file)
    for setting, runs in sc.loaded.items():
        if runs is not None:
            out += [f"## Beyond the paper: Pendulum {setting} (`{sc.profile}` profile)", "",
                    *beyond_paper_table(runs), ""]
    if any(r is not None for r in sc.loaded.values()):
        out += [f"## Checks against bugs (`{sc.profile}` profile)", "", *consistency_checks(sc.loaded), ""]
    out += [f"## Runs used (`{sc.profile}` profile)", ""]
    for setting, runs in sc.loaded.items():
        if runs is None:
            out.append(f"- {setting}: none")
            continue
        groups = runs.index.groupby("buffer", sort=False)
        out.append(f"- {setting} (config hash `{runs.cfg.config_hash()}`): "
                   + "; ".join(f"{buffer_label(b)} seeds {sorted(g['seed'])} "
                               f"({', '.join(g.sort_values('seed')['run_id'])})" for b, g in groups))
    for setting, ctrl in sc.controls.items():
        out.append(f"- {setting}: " + (f"HRBTS seeds {ctrl.seeds} ({', '.join(ctrl.run_ids)}), config hash "
                                       f"`{ctrl.cfg.config_hash()}`" if ctrl is not None else "none"))
    return [*out, ""]


def build_report(profiles: Sequence[str] | str, seeds: Mapping[str, list[int]] | list[int] | None = None,
                 results: str | Path | None = None, shipped: str | Path | None = None) -> str:
    """The whole Markdown report (see the module docstring): the verdict of each claim at each profile.

    Args:
        profiles: the profiles (scales) to set side by side; one that has no run at all is left out
            (and said so), unless it is the only one.
        seeds: per profile (a mapping) or for all of them (a list); ``None``: each profile's default.
    """
    profiles = [profiles] if isinstance(profiles, str) else list(profiles)
    if not isinstance(seeds, Mapping):
        seeds = {p: list(seeds) if seeds is not None else parse_seed_list(DEFAULT_SEEDS.get(p, "0")) for p in profiles}
    evaluated = [evaluate_scale(p, seeds[p], results, shipped) for p in profiles]
    scales = [sc for sc in evaluated if sc.has_runs] or evaluated[:1]
    empty = [sc.profile for sc in evaluated if sc not in scales]
    seed_text = "; ".join(f"{sc.profile}: {','.join(map(str, sc.seeds))}" for sc in scales)
    out = ["# Reproduction report: Pendulum", "",
           f"Generated by `python -m curiosity_paper report --profiles {','.join(profiles)}` (seeds asked for: "
           f"{seed_text}) at commit `{git_commit()}` on {time.strftime('%Y-%m-%d', time.gmtime())}. Every number "
           "below is computed from the runs listed at the end of each profile's part (their run ids name "
           "directories of `paper/results/`, each with a `run.json` holding the resolved config, its hash, the "
           "seed, the commit and the package versions). Intervals are 95 % percentile-bootstrap intervals of "
           f"the mean over seeds ({N_RESAMPLES} resamples); with 3 seeds they are wide, and a verdict is "
           "`holds` only "
           "when the intervals separate. Every table states the seeds per buffer it rests on.", ""]
    for sc in scales:
        out += [f"Profile `{sc.profile}`: see `paper/profiles/{sc.profile}.toml` for what it cuts relative to the "
                f"paper. " + PROFILE_NOTES.get(sc.profile, ""), ""]
    if empty:
        out += [f"No runs yet at the profile(s) {', '.join(f'`{p}`' for p in empty)}: left out.", ""]
    out += ["## Verdicts", "", "One column per profile (scale) that has runs.", "", *verdict_table(scales), ""]
    for i, claim in enumerate(scales[0].claims):
        out += [f"### ({claim.key}) {claim.text}", ""]
        for sc in scales:
            c = sc.claims[i]
            out += [f"#### At the `{sc.profile}` profile: **{c.verdict}**", ""]
            out += c.evidence or ["No runs of this setting exist yet at this profile."]
            out.append("")
    for sc in scales:
        out += _scale_sections(sc)
    out += ["## Deviations", "", *deviations_summary(), ""]
    return "\n".join(out)


def report_profiles(profile: str, profiles: str | None) -> list[str]:
    """The profiles a report covers: ``profiles`` (comma-separated) when given; else, for a scale of
    :data:`SCALES`, every scale (those without runs are left out when the report is built), so that the
    report sets the verdicts at each scale side by side; else ``profile`` alone (smoke)."""
    if profiles:
        return [p.strip() for p in profiles.split(",") if p.strip()]
    return list(SCALES) if profile in SCALES else [profile]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m curiosity_paper report",
                                     description="Write the reproduction report (never trains).")
    parser.add_argument("--profile", default="quick",
                        help="quick or paper: the report covers both scales that have runs; smoke: its own report")
    parser.add_argument("--profiles", default=None, help="comma-separated profiles to set side by side instead")
    parser.add_argument("--seeds", default=None,
                        help="seeds of --profile (of every one of --profiles); the others take their default")
    parser.add_argument("--results", default=None, help="local results cache (default: results/)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--out", default=None,
                        help="output file (default: paper/REPRODUCTION.md, or figures/REPRODUCTION-<profile>.md "
                             "for the smoke profile, whose numbers mean nothing)")
    args = parser.parse_args(argv)
    try:
        profiles = report_profiles(args.profile, args.profiles)
        seeds = {p: parse_seed_list(args.seeds if args.seeds is not None and (args.profiles or p == args.profile)
                                    else DEFAULT_SEEDS.get(p, "0")) for p in profiles}
        text = build_report(profiles, seeds, args.results, args.shipped)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    default = (paper_dir() / "REPRODUCTION.md" if any(p in SCALES for p in profiles)
               else FIGURES_DIR / f"REPRODUCTION-{'-'.join(profiles)}.md")
    out = Path(args.out) if args.out else default
    atomic_write_bytes(out, text.encode())
    print(f"wrote {out}")
    return 0
