"""The rules every claim of the report is read with: verdicts, intervals over seeds, a setting's runs and
their phase statistics, and the seed gate.

A verdict is ``holds`` when the claimed ordering is there and the 95 % intervals of the compared
buffers do not overlap, ``does not hold`` when the ordering is reversed with separated intervals or a
claimed fact is plainly absent, and ``inconclusive`` otherwise (including too few seeds). A claim whose
runs do not exist yet is ``not evaluated``. Phase verdicts use the whole-window mean, as Tables 5-9 print
it, with the late-phase statistic (``stat="end"``) beside it so that a reader sees whether the two readings
agree. :mod:`curiosity_paper.pendulum_claims` and :mod:`curiosity_paper.env_claims` read the paper's claims
with these rules; :mod:`curiosity_paper.report` writes them into ``paper/REPRODUCTION.md``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_paper.context import (
    ArtifactContext,
    open_artifact,
)
from curiosity_paper.labels import buffer_label
from curiosity_paper.views import (
    read_reported,
    scaled_detection_window,
    synthetic_composition,
    task_labels,
)
from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.algos.detector import detect
from curiosity_replay.analysis import metrics
from curiosity_replay.analysis.stats import bootstrap_mean_ci
from curiosity_replay.experiments.config import RunConfig, load_config

HOLDS, FAILS, UNCLEAR, NOT_RUN = "holds", "does not hold", "inconclusive", "not evaluated"


MIN_SEEDS = 2  # a verdict other than inconclusive needs an interval, so at least 2 seeds per buffer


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
    #: What the verdict reads on seeds too few to decide it (:func:`gate_on_seeds`), with their count, e.g.
    #: ``"1 seed reads: does not hold"``; None when the verdict stands as it is.
    reading: str | None = None


def ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """Mean over seeds and its 95 % percentile-bootstrap interval (degenerate for one seed).

    :func:`curiosity_replay.analysis.stats.bootstrap_mean_ci` with its defaults
    (:data:`~curiosity_replay.analysis.stats.N_RESAMPLES` resamples, seed 0): the figures' bands over the
    same seeds are the same numbers.
    """
    return bootstrap_mean_ci(np.asarray(values, float))


def fmt_ci(m: float, lo: float, hi: float, digits: int = 1) -> str:
    """``"m [lo, hi]"`` with ``digits`` decimals: a mean and its interval as every table of the report prints them."""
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


Rule = Callable[[Mapping[str, tuple[float, float, float]]], str]  # per-buffer (mean, low, high) -> a verdict


def first(best: str, higher: bool = True) -> Rule:
    """The rule "``best`` has the highest (``higher``) or lowest value" (:func:`best_is_separated`)."""
    return lambda stats: best_is_separated(dict(stats), best, higher)


def not_first(buffer: str) -> Rule:
    """The rule "``buffer`` does not have the highest value": :func:`first` with holds and does not hold
    swapped, so another buffer clear above it holds and ``buffer`` clear above all the others refutes it."""
    return lambda stats: {HOLDS: FAILS, FAILS: HOLDS}.get(v := best_is_separated(dict(stats), buffer), v)


def group_verdict(stats: Mapping[str, tuple[float, float, float]], group: Sequence[str]) -> str:
    """"The best buffer is one of ``group``": holds when the best member's interval clears every other
    buffer's; does not hold when a buffer outside the group clears every member's; inconclusive otherwise."""
    inside = {b: s for b, s in stats.items() if b in group}
    outside = {b: s for b, s in stats.items() if b not in group}
    if not inside or not outside:
        return NOT_RUN
    best = max(inside, key=lambda b: inside[b][0])
    if all(inside[best][1] > hi for _, _, hi in outside.values()):
        return HOLDS
    if any(all(lo > i_hi for _, _, i_hi in inside.values()) for _, lo, _ in outside.values()):
        return FAILS
    return UNCLEAR


def both(*verdicts: str) -> str:
    """A claim of several halves: holds when all hold, does not hold when one fails, inconclusive otherwise."""
    if FAILS in verdicts:
        return FAILS
    return HOLDS if all(v == HOLDS for v in verdicts) else UNCLEAR


def ahead(stats: Mapping[str, tuple[float, float, float]], above: Sequence[str], below: Sequence[str]) -> str:
    """"Every buffer of ``above`` has a higher value than every buffer of ``below``", read pair by pair on the
    (mean, low, high) intervals: holds when each of ``above`` has its interval clear above each of ``below``'s,
    does not hold when some buffer of ``below`` is clear above one of ``above``, inconclusive otherwise; not
    evaluated when a buffer named has no value."""
    if any(b not in stats for b in (*above, *below)):
        return NOT_RUN
    if any(stats[b][1] > stats[a][2] for a in above for b in below):
        return FAILS
    return HOLDS if all(stats[a][1] > stats[b][2] for a in above for b in below) else UNCLEAR


def hcb_second(stats: Mapping[str, tuple[float, float, float]]) -> str:
    """HRBTS above HCB, and HCB above HRB, MTR and FIFO (:func:`ahead`)."""
    return both(ahead(stats, ("hrbts",), ("hcb",)), ahead(stats, ("hcb",), ("hrb", "mtr", "fifo")))


def in_paper_order(buffers: Iterable[str]) -> list[str]:
    """``buffers`` with the paper's five first, in its order, then any others as given."""
    given = list(buffers)
    return [b for b in PAPER_BUFFERS if b in given] + [b for b in given if b not in PAPER_BUFFERS]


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
        """The resolved configuration the runs share (the setting at this profile)."""
        return self.ctx.config

    def seeds_of(self, buffer: str) -> list[int]:
        """The seeds of ``buffer`` that have a run, ascending."""
        return sorted(self.index.loc[self.index["buffer"] == buffer, "seed"].tolist())

    @property
    def seed_counts(self) -> dict[str, int]:
        """Seeds per buffer that have a run (titles state them)."""
        return {b: int(n) for b, n in self.index.groupby("buffer", sort=False)["seed"].nunique().items()}


def load_setting(setting: str, profile: str, seeds: list[int], results: str | Path | None,
                 shipped: str | Path | None, buffers: Sequence[str] = PAPER_BUFFERS,
                 env: str = "pendulum") -> SettingRuns | None:
    """The existing runs of ``env``'s ``setting`` (``None`` if there is none)."""
    kwargs: dict[str, Any] = {}
    if results is not None:
        kwargs["results"] = results
    name = f"report_{setting}" if env == "pendulum" else f"report_{env}_{setting}"
    ctx = open_artifact(name, env=env, setting=setting, profile=profile, seeds=seeds,
                        buffers=list(buffers), shipped=shipped, **kwargs)
    try:
        index = ctx.ensure_runs(missing="skip", progress=False)
    except RuntimeError:
        return None
    return SettingRuns(ctx, index, ctx.table("eval"), ctx.table("composition"), ctx.table("boundaries"))


# ------------------------------------------------------------------------------------- the claims
def lacks(runs: SettingRuns | None, needed: Sequence[str], claim: Claim) -> bool:
    """True (and the claim says why) when a buffer the claim compares has no run: no verdict then."""
    if runs is None:
        return True
    absent = [b for b in needed if b not in set(runs.index["buffer"])]
    if absent:
        claim.evidence.append(f"Not evaluated: no runs yet of {', '.join(buffer_label(b) for b in absent)}.")
    return bool(absent)


def values_by_buffer(frame: pd.DataFrame, value: str) -> dict[str, np.ndarray]:
    """Per buffer, the column ``value`` of ``frame`` (columns buffer, seed, ``value``; a row per run), by seed."""
    return {b: g.sort_values("seed")[value].to_numpy(float) for b, g in frame.groupby("buffer", sort=False)}


def snapshot_evenness(runs: SettingRuns, step: int) -> dict[str, tuple[float, float, float]]:
    """Per buffer, the evenness of the non-FIFO part at snapshot ``step``: mean over seeds [95 % CI]."""
    cps = list(zip(runs.cfg.schedule.change_points, segment_tasks(runs.cfg), strict=True))
    even = metrics.evenness_table(runs.comp, cps, view="non_fifo")
    at = even[even["step"] == step]
    return {b: ci(v) for b, v in values_by_buffer(at, "evenness").items()}


def segment_tasks(cfg: RunConfig) -> list[int]:
    """Task id of every segment of a piecewise (prolonged / frequent) schedule."""
    return list(cfg.schedule.segment_tasks)  # type: ignore[attr-defined]


def oracle_evenness(cfg: RunConfig) -> float:
    """Evenness at T of the ``oracle`` (HRBTS told the true boundaries, fed the schedule with no learner,
    :func:`curiosity_paper.views.synthetic_composition`) over the tasks seen before T: the reference for
    HRBTS's evenness in a piecewise setting."""
    T = cfg.total_steps
    final = synthetic_composition(cfg, "oracle").query("step == @T")
    seen = sorted({t for c, t in zip(cfg.schedule.change_points, segment_tasks(cfg), strict=True) if c < T})
    shares = final.set_index("task")["share"].reindex(seen, fill_value=0.0).to_numpy()
    return float(metrics.evenness(shares, len(seen)))


PHASE_STATS = ("mean", "end")


def phase_per_seed(runs: SettingRuns, phase: int, eval_task: int, stat: str = "mean") -> dict[str, np.ndarray]:
    """Per buffer, the seeds' phase statistics (:func:`phase_frame`), in seed order."""
    return values_by_buffer(phase_frame(runs, phase, eval_task, stat), "return")


def phase_frame(runs: SettingRuns, phase: int, eval_task: int, stat: str = "mean") -> pd.DataFrame:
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


def both_stats_evidence(runs: SettingRuns, phase: int, eval_task: int, rule: Rule) -> tuple[dict, list[str]]:
    """(whole-window stats, evidence) of one phase × test task: the mean the verdict uses, then the
    late-phase statistic beside it, each with the seeds per buffer, and what ``rule`` reads on the latter."""
    frame = phase_frame(runs, phase, eval_task)
    whole = {b: ci(v) for b, v in values_by_buffer(frame, "return").items()}
    late = {b: ci(v) for b, v in phase_per_seed(runs, phase, eval_task, "end").items()}
    n = runs.seed_counts
    lines = ["| buffer | whole-window mean [95 % CI] (the verdict's) | whole-window mean per seed | "
             "late-phase `end` [95 % CI] | seeds |", "|---|---|---|---|---|"]
    for b in [b for b in PAPER_BUFFERS if b in whole]:
        lines.append(f"| {buffer_label(b)} | {fmt_ci(*whole[b])} | {by_seed(frame[frame['buffer'] == b])} | "
                     f"{fmt_ci(*late[b])} | {n.get(b, 0)} |")
    return whole, [*lines, "", f"On the late-phase statistic the same rule would read: {rule(late)}."]


def phase_claim(c: Claim, runs: SettingRuns | None, parts: Sequence[tuple[int, int, Rule, str]]) -> Claim:
    """``c`` read on whole-window phase means (SPEC §2 v), as the paper's Tables 5-9 print them: ``parts``
    are (phase, 1-based; test task, 0-based; the rule on the per-buffer stats; what it says), and the claim
    holds when every part does (:func:`both`); not evaluated unless all five buffers have runs."""
    if runs is None or lacks(runs, PAPER_BUFFERS, c):
        return c
    verdicts = []
    labels = task_labels(runs.cfg)
    for phase, task, rule, what in parts:
        stats, lines = both_stats_evidence(runs, phase, task, rule)
        verdicts.append(rule(stats))
        start, end, _ = runs.cfg.schedule.phases[phase - 1]
        c.evidence += [*([""] if c.evidence else []),
                       f"{what}: return on {labels[task]} in phase {phase} [{start}, {end}) ({verdicts[-1]}; "
                       "whole-window mean, as the paper's tables print it):", "", *lines]
    c.verdict = both(*verdicts)
    c.runs.append(runs)
    return c


def by_seed(frame: pd.DataFrame) -> str:
    """``"seed 0: -301.2, seed 1: -313.6"``: one buffer's per-seed values (columns seed, return), so a
    reader sees whether one seed alone widens an interval."""
    return ", ".join(f"seed {int(r['seed'])}: {r['return']:.1f}" for _, r in frame.sort_values("seed").iterrows())


def detection_verdict(per_seed: Mapping[int, int]) -> str:
    """First half of (f), "detects no task boundaries": a count, so one detection on one seed refutes it.

    Holds when HRBTS detects nothing on each of at least :data:`MIN_SEEDS` seeds; inconclusive with fewer.
    """
    if any(n > 0 for n in per_seed.values()):
        return FAILS
    return HOLDS if len(per_seed) >= MIN_SEEDS else (UNCLEAR if per_seed else NOT_RUN)


def evenness_claim(key: str, text: str, runs: SettingRuns | None,
                    rule: Callable[[dict], str] = lambda s: best_is_separated(s, "hrbts")) -> Claim:
    """A claim on the evenness of the non-FIFO part at T, read by ``rule`` on its per-buffer stats (default:
    HRBTS first and separated); not evaluated unless all five buffers have runs."""
    c = Claim(key, text)
    if runs is None or lacks(runs, PAPER_BUFFERS, c):
        return c
    T = runs.cfg.total_steps
    stats = snapshot_evenness(runs, T)
    c.verdict = rule(stats)
    c.runs.append(runs)
    c.evidence += [f"Evenness E = −Σ p ln p / ln K of the non-FIFO part at s = T = {T} (1 = every task seen so "
                   "far holds the same share):", "", *stats_table(stats, "E at T", seeds=runs.seed_counts)]
    return c


def boundary_detection(runs: SettingRuns) -> tuple[str, list[str]]:
    """HRBTS's live detections in the prolonged ``runs`` against the schedule's change points (SPEC §7 item 5):
    ``holds`` when every seed has recall 1 and precision >= 0.5 (a detection matches change point g in
    [g, g + W), W = 10 000 paper steps scaled), ``does not hold`` below a mean recall of 0.5, ``inconclusive``
    between; with a sentence and a per-seed table (detections, precision, recall, latencies) as evidence."""
    cfg = runs.cfg
    window = scaled_detection_window(cfg)
    seeds = runs.index.loc[runs.index["buffer"] == "hrbts", ["buffer", "seed"]]
    bounds = runs.bounds[runs.bounds["buffer"] == "hrbts"] if len(runs.bounds) else runs.bounds
    table = metrics.detection_table(bounds, cfg.schedule.change_points, window=window,
                                    front_capacity=cfg.front_size, runs=seeds)
    recall = table["recall"].to_numpy(float)
    precision = table["precision"].to_numpy(float)
    if np.all(recall == 1) and np.all(np.nan_to_num(precision) >= 0.5):
        verdict = HOLDS
    elif np.nanmean(recall) < 0.5:
        verdict = FAILS
    else:
        verdict = UNCLEAR
    rows = ["| seed | detections (step of the triggering transition) | precision | recall | mean latency | "
            "decision latency (+C_f) |", "|---|---|---|---|---|---|"]
    for _, r in table.sort_values("seed").iterrows():
        steps = bounds.loc[bounds["seed"] == r["seed"], "step"].tolist() if len(bounds) else []
        latencies = [r["mean_latency"], r.get("mean_decision_latency", np.nan)]  # NaN: no detection matched
        latency_cells = " | ".join("–" if np.isnan(v) else f"{v:.0f}" for v in latencies)
        rows.append(f"| {r['seed']} | {', '.join(map(str, steps)) or 'none'} | {r['precision']:.2f} | "
                    f"{r['recall']:.2f} | {latency_cells} |")
    lines = [f"True change points {list(cfg.schedule.change_points[1:])}; a detection matches the first one "
             f"in [g, g + {window}) (SPEC §7 item 5, W = 10 000 paper steps scaled); HRBTS seeds: "
             f"{len(seeds)}.", "", *rows, ""]
    return verdict, lines


def detector_replay(runs: SettingRuns) -> list[str]:
    """What lies behind HRBTS's detections: the checks against a bug behind a detection claim ((f), (h4), ...).

    Per HRBTS run, from its recorded detector trace (the curiosity of every transition offered to the
    long-term part): each detection with the task there, the quiet count K it fired on and the window's σ
    (SPEC §3.7: a candidate is σ + δ > 1/m), or for a run without any, the offer where σ came closest;
    whether the offline detector (:func:`curiosity_replay.algos.detector.detect`, an independent
    implementation) finds the same boundaries on the same stream; and what it finds there with the paper's
    unscaled k, since the profile scales k with time while the curiosity spikes that trigger a detection are
    not stretched by it.
    """
    cfg = runs.cfg
    det = cfg.detector
    paper_k = load_config(cfg.env, cfg.setting, "paper").detector.k
    trace = runs.ctx.table("detector", buffers=["hrbts"])
    detecting = set(runs.bounds.loc[runs.bounds["buffer"] == "hrbts", "seed"]) if len(runs.bounds) else set()
    untraced = sorted(detecting - set(trace["seed"])) if len(trace) else sorted(detecting)
    symbol = cfg.task_names[0].split("=")[0] if "=" in cfg.task_names[0] else None  # l, p; Meta-World: names

    def task_at(env_time: int) -> str:
        value = cfg.schedule.value(env_time)
        return f"{value:.2f}" if symbol else cfg.task_names[int(value)]

    rows = [f"| seed | detection (offer index) | {symbol or 'task'} there | K before | window σ | offline, same k | "
            f"offline, paper's k = {paper_k} |", "|---|---|---|---|---|---|---|"]
    agree = True
    for seed, tr in (trace.groupby("seed", sort=True) if len(trace) else ()):
        tr = tr.sort_values("index")
        values = tr["value"].to_numpy(float)
        recorded = np.flatnonzero(tr["boundary"].to_numpy(bool))
        offline = detect(values, det.n, det.k, det.m)
        agree &= np.array_equal(offline, recorded)
        with_paper_k = detect(values, det.n, paper_k, det.m)
        quiet = tr["quiet_count"].to_numpy()
        std = tr["std"].to_numpy(float)
        env_time = tr["env_time"].to_numpy()
        cells = [(f"{i}", task_at(int(env_time[i])), f"{quiet[i - 1]}", f"{std[i]:.3f}") for i in recorded]
        if not cells and np.isfinite(std).any():  # where the run came closest to a candidate (σ largest)
            i = int(np.nanargmax(std))
            cells = [(f"none (largest σ: {i})", task_at(int(env_time[i])), f"{quiet[i - 1]}", f"{std[i]:.3f}")]
        cells = cells or [("none", "–", "–", "–")]
        for j, cell in enumerate(cells):
            same = (", ".join(map(str, offline)) or "none") if j == 0 else ""
            paper = (", ".join(map(str, with_paper_k)) or "none") if j == 0 else ""
            rows.append(f"| {seed if j == 0 else ''} | {' | '.join(cell)} | {same} | {paper} |")
    if untraced or not len(trace):
        check = f"cannot check them: no detector trace of seed {', '.join(map(str, untraced)) or 'any'}."
    elif agree:
        check = ("finds exactly the recorded boundaries on every run's stream, so the detections are what the "
                 "specified rule gives on that signal, not a bug in the streaming detector.")
    else:
        check = "does NOT reproduce the recorded boundaries on some run: suspect the streaming detector or the trace."
    return [f"Detector traces of the HRBTS runs (n = {det.n}, k = {det.k}, m = {det.m}: a detection is a "
            f"value whose window has σ > 1/m = {1 / det.m:.3f} after more than k quiet values; a candidate "
            "restarts the quiet count, so none fires within k values after a detection). The offline "
            "detector, an independent implementation, "
            + check + " " + _paper_k_note(det.k, paper_k), "", *rows]


def _paper_k_note(k: int, paper_k: int) -> str:
    """What the replay with the paper's k shows, given the profile's ``k``."""
    if k == paper_k:
        return "The last column replays the same stream with the paper's k, which this profile keeps."
    return ("The last column replays the same stream with the paper's k. The profile scales k by the time scale, "
            "but not the curiosity spikes that trigger a detection, so here a spike can fire after a quiet "
            "stretch too short to fire in the paper (a replay, not a paper-profile run: with the paper's T the "
            "stream itself would differ).")


def seed_count(n: int) -> str:
    """``"1 seed"``, ``"3 seeds"``, ``"0 seeds"``."""
    return f"{n} seed{'' if n == 1 else 's'}"


# ------------------------------------------------------------------------------------------ tables
def phase_table_with_ci(runs: SettingRuns, reported_file: str) -> list[str]:
    """Tables 5 / 8 as Markdown: ours as mean [95 % CI] over seeds beside the paper's mean ± std."""
    paper = read_reported(reported_file)
    labels = task_labels(runs.cfg)
    lines = []
    n = runs.seed_counts
    for phase, (start, end, task) in enumerate(runs.cfg.schedule.phases, start=1):
        lines += [f"**Phase {phase}** [{start}, {end}), learner on {labels[task]}", "",
                  "| test task | " + " | ".join(f"{buffer_label(b)} ({seed_count(n.get(b, 0))})"
                                               for b in PAPER_BUFFERS) + " |",
                  "|---|" + "---|" * len(PAPER_BUFFERS)]
        for eval_task in range(3):
            per = phase_per_seed(runs, phase, eval_task)
            late = phase_per_seed(runs, phase, eval_task, "end")
            cells = []
            for b in PAPER_BUFFERS:
                p = paper[(paper["phase"] == phase) & (paper["eval_task"] == eval_task + 1)
                          & (paper["buffer"] == buffer_label(b))]
                ptxt = f"{p['mean'].iloc[0]:.1f} ± {p['std'].iloc[0]:.1f}" if len(p) else "–"
                ours = fmt_ci(*ci(per[b])) if b in per else "–"
                late_txt = fmt_ci(*ci(late[b])) if b in late else "–"
                cells.append(f"{ours}<br>end {late_txt}<br>paper {ptxt}")
            lines.append(f"| {labels[eval_task]} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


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
        c.reading = f"{seed_count(min(short.values()))} reads: {c.verdict}"
        names = ", ".join(f"{buffer_label(b)} ({seed_count(short[b])})" for b in in_paper_order(short))
        c.evidence.append(f"Fewer than {MIN_SEEDS} seeds so far for {names}: an interval over one seed is a "
                          f"point, so the verdict stays inconclusive (on these seeds the claim would read: "
                          f"{c.verdict}).")
        c.verdict = UNCLEAR

