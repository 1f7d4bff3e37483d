"""``paper/REPRODUCTION.md``: our numbers beside the paper's, with intervals and a verdict per claim.

``python -m curiosity_replay report --profile quick --seeds 0-2`` reads the runs that exist (the shipped
``paper/results/`` and the local ``results/``; it never trains), evaluates the paper's claims about
Pendulum (issue 6, claims a-g below) on them, sets Tables 5 and 8 beside the paper's Appendix C
numbers with 95 % bootstrap intervals over seeds, and lists the deviations of ``paper/DEVIATIONS.md``.

A verdict is ``holds`` when the claimed ordering is there and the 95 % intervals of the compared
buffers do not overlap, ``does not hold`` when the ordering is reversed with separated intervals or a
claimed fact is plainly absent, and ``inconclusive`` otherwise (including too few seeds). A claim whose
runs do not exist yet is ``not evaluated``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_replay import metrics
from curiosity_replay.config import RunConfig, paper_dir
from curiosity_replay.plots import buffer_label
from curiosity_replay.reproduce import DEFAULT_SEEDS, ArtifactContext, open_artifact, parse_seed_list
from curiosity_replay.results import git_commit
from curiosity_replay.views import read_reported, scaled_detection_window, task_labels

HOLDS, FAILS, UNCLEAR, NOT_RUN = "holds", "does not hold", "inconclusive", "not evaluated"
REPS = 5000
MIN_SEEDS = 2  # a verdict other than inconclusive needs an interval, so at least 2 seeds per buffer
PAPER_BUFFERS_ORDER = ("fifo", "hrb", "mtr", "hrbts", "hcb")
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


def ci(values: Sequence[float] | np.ndarray) -> tuple[float, float, float]:
    """Mean over seeds and its 95 % percentile-bootstrap interval (degenerate for one seed)."""
    return metrics.bootstrap_mean_ci(np.asarray(values, float), reps=REPS, seed=0)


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


def stats_table(stats: dict[str, tuple[float, float, float]], header: str, digits: int = 3) -> list[str]:
    lines = [f"| buffer | {header} (mean over seeds [95 % CI]) |", "|---|---|"]
    for b in [b for b in PAPER_BUFFERS_ORDER if b in stats] + [b for b in stats if b not in PAPER_BUFFERS_ORDER]:
        lines.append(f"| {buffer_label(b)} | {fmt_ci(*stats[b], digits=digits)} |")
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
    c.evidence += [f"Evenness E = −Σ p ln p / ln K of the non-FIFO part at s = T = {T} (SPEC §7 item 6; 1 = "
                   "every task seen so far holds the same share):", "", *stats_table(stats, "E at T")]
    second = pro.cfg.schedule.change_points[-1]  # Fig. 10's middle snapshot: the end of the dominant task
    mid = _snapshot_evenness(pro, second)
    if mid:
        c.evidence += ["", f"The same at s = {second}, the end of the dominant task (two tasks seen):", "",
                       *stats_table(mid, f"E at {second}")]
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
    c.evidence += [f"Non-FIFO shares of HRB at s = T = {T} against the share of time each task had among the "
                   f"{len(offered)} transitions offered to its reservoir (largest gap {worst:.3f}; holds below "
                   "0.03):", "", "| task | time share | HRB share |", "|---|---|---|", *rows]
    return c


def claim_c(pro: SettingRuns | None) -> Claim:
    c = Claim("c", "MTR is the most biased towards recent data (among the buffers that keep old data: all "
                   "but FIFO, which by construction holds only the newest N).")
    if pro is None or _lacks(pro, PAPER_BUFFERS_ORDER[1:], c):
        return c
    T = pro.cfg.total_steps
    comp = pro.comp[(pro.comp["step"] == T) & (pro.comp["buffer"] != "fifo")]
    weighted = comp.assign(w=comp["count"] * comp["mean_step"])
    ages = weighted.groupby(["buffer", "seed"], as_index=False)[["w", "count"]].sum()
    ages["age"] = T - ages["w"] / ages["count"]
    stats = {b: ci(v) for b, v in _per_seed(ages, "age").items()}
    c.verdict = best_is_separated(stats, "mtr", higher=False)
    c.evidence += [f"Mean age (T − mean `step`) of the whole buffer's transitions at s = T = {T}, in env steps "
                   "(lower = more recent):", "", *stats_table(stats, "mean age", digits=0)]
    return c


def _phase_per_seed(runs: SettingRuns, phase: int, eval_task: int) -> dict[str, np.ndarray]:
    """Per-seed phase statistic (SPEC §2 v) of ``phase`` (1-based) on ``eval_task`` (0-based)."""
    start, end, _ = runs.cfg.schedule.phases[phase - 1]
    curve = metrics.eval_curve(runs.evals)
    inside = curve[(curve["step"] >= start) & (curve["step"] < end) & (curve["eval_task"] == eval_task)]
    per = inside.groupby(["buffer", "seed"], as_index=False)["return"].mean()
    return _per_seed(per, "return")


def claim_d(pro: SettingRuns | None) -> Claim:
    c = Claim("d", "In the prolonged setting HRBTS forgets the short initial task (l = 1.0) least by the end of "
                   "phase 2 (paper, Table 5 phase 2, l = 1.0: HRBTS −368.8 vs −791.9 to −911.9).")
    if pro is None or _lacks(pro, PAPER_BUFFERS_ORDER, c):
        return c
    stats = {b: ci(v) for b, v in _phase_per_seed(pro, 2, 0).items()}
    c.verdict = best_is_separated(stats, "hrbts")
    start, end, _ = pro.cfg.schedule.phases[1]
    c.evidence += [f"Mean evaluation return on l = 1.0 over phase 2 [{start}, {end}) (SPEC §2 v), per buffer:", "",
                   *stats_table(stats, "return on l = 1.0, phase 2", digits=1)]
    return c


def claim_e(freq: SettingRuns | None) -> Claim:
    c = Claim("e", "In the frequent setting HCB keeps the most even composition and remembers l = 1.0 best.")
    if freq is None or _lacks(freq, PAPER_BUFFERS_ORDER, c):
        return c
    T = freq.cfg.total_steps
    even = _snapshot_evenness(freq, T)
    ret = {b: ci(v) for b, v in _phase_per_seed(freq, 3, 0).items()}
    v1, v2 = best_is_separated(even, "hcb"), best_is_separated(ret, "hcb")
    c.verdict = HOLDS if v1 == v2 == HOLDS else (FAILS if FAILS in (v1, v2) else UNCLEAR)
    start, end, _ = freq.cfg.schedule.phases[2]
    c.evidence += [f"Evenness of the non-FIFO part at s = T = {T} ({v1}):", "", *stats_table(even, "E at T"), "",
                   f"Mean return on l = 1.0 over Table 8's phase 3 [{start}, {end}) ({v2}):", "",
                   *stats_table(ret, "return on l = 1.0, phase 3", digits=1)]
    return c


def claim_f(sine: SettingRuns | None) -> Claim:
    c = Claim("f", "In the sine setting the curiosity-based buffers detect no task boundaries and do not beat "
                   "FIFO or MTR.")
    if sine is None or _lacks(sine, PAPER_BUFFERS_ORDER, c):
        return c
    n_det = {b: int(len(sine.bounds[sine.bounds["buffer"] == b])) if len(sine.bounds) else 0 for b in ("hrbts",)}
    hrbts_seeds = sine.seeds_of("hrbts")
    hrbts_bounds = sine.bounds[sine.bounds["buffer"] == "hrbts"] if len(sine.bounds) else sine.bounds
    det_per_seed = {s: int((hrbts_bounds["seed"] == s).sum()) if len(hrbts_bounds) else 0 for s in hrbts_seeds}
    curve = metrics.eval_curve(sine.evals)
    last = sorted(curve["step"].unique())[-3:]
    final = curve[curve["step"].isin(last)].groupby(["buffer", "seed"], as_index=False)["return"].mean()
    stats = {b: ci(v) for b, v in _per_seed(final, "return").items()}
    curious_best = max(stats[b][0] for b in ("hrbts", "hcb") if b in stats) if stats else np.nan
    base = [b for b in ("fifo", "mtr") if b in stats]
    base_top = max((stats[b][2] for b in base), default=np.inf)
    # the curiosity buffers whose interval lies clear above FIFO's and MTR's
    winners = [buffer_label(cb) for cb in ("hrbts", "hcb") if cb in stats and stats[cb][1] > base_top]
    beats = bool(winners)
    no_detection = n_det["hrbts"] == 0
    # The claim is a conjunction. Detections are counts, not estimates: when HRBTS detects boundaries on
    # every one of at least MIN_SEEDS seeds, its first half fails whatever the returns say.
    detects_always = len(det_per_seed) >= MIN_SEEDS and all(n > 0 for n in det_per_seed.values())
    if detects_always:
        c.verdict = FAILS
        c.gated_by = ("hrbts",)
    elif not base or not any(b in stats for b in ("hrbts", "hcb")):
        c.verdict = UNCLEAR
    elif no_detection and not beats:
        c.verdict = HOLDS
    elif beats:
        c.verdict = FAILS
    else:
        c.verdict = UNCLEAR
    per_seed = ", ".join(f"seed {s}: {n}" for s, n in det_per_seed.items())
    c.evidence += [f"Boundaries detected by HRBTS over all its sine runs: {n_det['hrbts']} "
                   f"({len(hrbts_seeds)} seeds; {per_seed})."
                   + (" It detects boundaries on every seed, so the claim's first half (no detections) does "
                      "not hold, whatever the returns below say." if detects_always else ""), "",
                   f"Final performance: mean return over the three test tasks and the last 3 evaluations "
                   f"(steps {', '.join(map(str, last))}); best curiosity buffer {curious_best:.1f}:", "",
                   *stats_table(stats, "final mean return", digits=1)]
    if base and winners:
        c.evidence += ["", f"Beats FIFO and MTR (lower end of its interval above the upper ends of theirs): "
                       f"{', '.join(winners)}. So the claim's second half (no gain over FIFO or MTR) does not "
                       "hold either."]
    elif base:
        c.evidence += ["", "No curiosity-based buffer's interval lies clear above FIFO's and MTR's: the "
                       "returns do not contradict the claim's second half."]
    if sine.ctx is not None and det_per_seed:
        c.evidence += ["", *sine_detection_checks(sine)]
    return c


def sine_detection_checks(sine: SettingRuns) -> list[str]:
    """What lies behind HRBTS's sine detections (the checks against a bug behind claim (f)).

    Per HRBTS run, from its recorded detector trace (the curiosity of every transition offered to the
    long-term part): each detection with the task value l there, the quiet count K it fired on and the
    window's σ (SPEC §3.7: a candidate is σ + δ > 1/m); whether the offline detector
    (:func:`curiosity_replay.detector.detect`, an independent implementation) finds the same boundaries on
    the same stream; and what it finds there with the paper's unscaled k, since the profile scales k with
    time while the curiosity spikes that trigger a detection are not stretched by it.
    """
    from curiosity_replay.config import load_config
    from curiosity_replay.detector import detect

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


def claim_g(pro: SettingRuns | None) -> Claim:
    c = Claim("g", "The detector finds the true boundaries in the prolonged setting.")
    if pro is None or _lacks(pro, ["hrbts"], c):
        return c
    cfg = pro.cfg
    window = scaled_detection_window(cfg)
    runs = pro.index.loc[pro.index["buffer"] == "hrbts", ["buffer", "seed"]]
    bounds = pro.bounds[pro.bounds["buffer"] == "hrbts"] if len(pro.bounds) else pro.bounds
    table = metrics.detection_table(bounds, cfg.schedule.change_points, window=window,
                                    front_capacity=cfg.front_size, runs=runs)
    recall = table["recall"].to_numpy(float)
    precision = table["precision"].to_numpy(float)
    if np.all(recall == 1) and np.all(np.nan_to_num(precision) >= 0.5):
        c.verdict = HOLDS
    elif np.nanmean(recall) < 0.5:
        c.verdict = FAILS
    else:
        c.verdict = UNCLEAR
    rows = ["| seed | detections (step of the triggering transition) | precision | recall | mean latency | "
            "decision latency (+C_f) |", "|---|---|---|---|---|---|"]
    for _, r in table.sort_values("seed").iterrows():
        steps = bounds.loc[bounds["seed"] == r["seed"], "step"].tolist() if len(bounds) else []
        rows.append(f"| {r['seed']} | {', '.join(map(str, steps)) or 'none'} | {r['precision']:.2f} | "
                    f"{r['recall']:.2f} | {r['mean_latency']:.0f} | {r.get('mean_decision_latency', np.nan):.0f} |")
    c.evidence += [f"True change points {list(cfg.schedule.change_points[1:])}; a detection matches the first one "
                   f"in [g, g + {window}) (SPEC §7 item 5, W = 10 000 paper steps scaled):", "", *rows]
    return c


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
    head = ["| buffer | final IQM [CI] | AUC [CI] |"]
    if len(forget):
        head[0] += " forgetting of l = 1.0 [CI] | mean forgetting |"
    if len(even):
        head[0] += " evenness at T |"
    lines = [head[0], "|" + "---|" * (head[0].count("|") - 1)]
    for b in [b for b in PAPER_BUFFERS_ORDER if b in set(curve["buffer"])]:
        X = at_t[at_t["buffer"] == b].pivot_table(index="seed", columns="eval_task", values="smoothed").to_numpy()
        iqm = metrics.stratified_bootstrap_ci(X, reps=REPS, seed=0)
        auc = curve[curve["buffer"] == b].groupby("seed")["return"].mean().to_numpy()
        row = f"| {buffer_label(b)} | {fmt_ci(*iqm)} | {fmt_ci(*ci(auc))} |"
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
    (:func:`curiosity_replay.views.synthetic_composition`), and the ``oracle`` reference (HRBTS told the
    true boundaries) beside HRBTS's evenness."""
    from curiosity_replay.views import synthetic_composition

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
            lines.append(f"| {setting} | {buffer_label(b)} | {', '.join(f'{v:.3f}' for v in ours)} | "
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
    for phase, (start, end, task) in enumerate(runs.cfg.schedule.phases, start=1):
        lines += [f"**Phase {phase}** [{start}, {end}), learner on {labels[task]}", "",
                  "| test task | " + " | ".join(buffer_label(b) for b in PAPER_BUFFERS_ORDER) + " |",
                  "|---|" + "---|" * len(PAPER_BUFFERS_ORDER)]
        for eval_task in range(3):
            per = _phase_per_seed(runs, phase, eval_task)
            cells = []
            for b in PAPER_BUFFERS_ORDER:
                p = paper[(paper["phase"] == phase) & (paper["eval_task"] == eval_task + 1)
                          & (paper["buffer"] == buffer_label(b))]
                ptxt = f"{p['mean'].iloc[0]:.1f} ± {p['std'].iloc[0]:.1f}" if len(p) else "–"
                ours = fmt_ci(*ci(per[b])) if b in per else "–"
                cells.append(f"{ours}<br>paper {ptxt}")
            lines.append(f"| {labels[eval_task]} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def deviations_summary() -> list[str]:
    path = paper_dir() / "DEVIATIONS.md"
    heads = [line.lstrip("# ").strip() for line in path.read_text().splitlines() if line.startswith("## ")]
    return [f"The runs follow `paper/DEVIATIONS.md` (sections: {'; '.join(heads)})."]


def build_report(profile: str, seeds: list[int], results: str | Path | None = None,
                 shipped: str | Path | None = None) -> str:
    """The whole Markdown report (see the module docstring)."""
    loaded = {s: load_setting(s, profile, seeds, results, shipped) for s in ("prolonged", "frequent", "sine")}
    claims = [claim_a(loaded["prolonged"]), claim_b(loaded["prolonged"]), claim_c(loaded["prolonged"]),
              claim_d(loaded["prolonged"]), claim_e(loaded["frequent"]), claim_f(loaded["sine"]),
              claim_g(loaded["prolonged"])]
    settings = dict(zip("abcdefg", ["prolonged"] * 4 + ["frequent", "sine", "prolonged"], strict=True))
    for c in claims:
        runs = loaded[settings[c.key]]
        if runs is not None and c.verdict in (HOLDS, FAILS):
            gate = runs.index if c.gated_by is None else runs.index[runs.index["buffer"].isin(c.gated_by)]
            fewest = int(gate.groupby("buffer")["seed"].nunique().min())
            if fewest < MIN_SEEDS:
                c.evidence.append(f"Only {fewest} seed so far: its interval is a point, so the verdict stays "
                                  f"inconclusive (on this seed the claim would read: {c.verdict}).")
                c.verdict = UNCLEAR
    out = ["# Reproduction report: Pendulum", "",
           f"Generated by `python -m curiosity_replay report --profile {profile} --seeds "
           f"{','.join(map(str, seeds))}` at commit `{git_commit()}` on "
           f"{time.strftime('%Y-%m-%d', time.gmtime())}. Every number below is computed from the runs listed "
           "at the end (their run ids name directories of `paper/results/`, each with a `run.json` holding "
           "the resolved config, its hash, the seed, the commit and the package versions). Intervals are 95 % "
           f"percentile-bootstrap intervals of the mean over seeds ({REPS} resamples); with 3 seeds they are "
           "wide, and a verdict is `holds` only when the intervals separate.", "",
           f"Profile `{profile}`: see `paper/profiles/{profile}.toml` for what it cuts relative to the paper. "
           + PROFILE_NOTES.get(profile, ""), "", "## Verdicts", "", "| claim | verdict |", "|---|---|"]
    out += [f"| ({c.key}) {c.text} | **{c.verdict}** |" for c in claims]
    out.append("")
    for c in claims:
        out += [f"### ({c.key}) {c.text}", "", f"Verdict: **{c.verdict}**.", ""]
        out += c.evidence or ["No runs of this setting exist yet at this profile."]
        out.append("")
    for setting, file, name in (("prolonged", "table5_pendulum_prolonged.csv", "Table 5"),
                                ("frequent", "table8_pendulum_frequent.csv", "Table 8")):
        runs = loaded[setting]
        out += [f"## {name}: Pendulum {setting}, ours beside the paper's", ""]
        if runs is None:
            out += ["No runs yet.", ""]
            continue
        out += ["Ours: per seed the mean evaluation return inside the phase window (SPEC §2 v), then the mean "
                "over seeds [95 % CI]. The paper's: mean ± std over 8 seeds, as printed.", ""]
        out += phase_table_with_ci(runs, file)
    for setting, runs in loaded.items():
        if runs is not None:
            out += [f"## Beyond the paper: Pendulum {setting}", "", *beyond_paper_table(runs), ""]
    out += ["## Checks against bugs", "", *consistency_checks(loaded), ""]
    out += ["## Deviations", "", *deviations_summary(), "", "## Runs used", ""]
    for setting, runs in loaded.items():
        if runs is None:
            out.append(f"- {setting}: none")
            continue
        idx = runs.index
        groups = idx.groupby("buffer", sort=False)
        out.append(f"- {setting} (config hash `{runs.cfg.config_hash()}`): "
                   + "; ".join(f"{buffer_label(b)} seeds {sorted(g['seed'])} "
                               f"({', '.join(g.sort_values('seed')['run_id'])})" for b, g in groups))
    out.append("")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m curiosity_replay report",
                                     description="Write the reproduction report (never trains).")
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--seeds", default=None, help="default: the profile's (0-2 for quick)")
    parser.add_argument("--results", default=None, help="local results cache (default: results/)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--out", default=None,
                        help="output file (default: paper/REPRODUCTION.md, or figures/REPRODUCTION-<profile>.md "
                             "for the smoke profile, whose numbers mean nothing)")
    args = parser.parse_args(argv)
    try:
        seeds = parse_seed_list(args.seeds if args.seeds is not None else DEFAULT_SEEDS.get(args.profile, "0"))
        text = build_report(args.profile, seeds, args.results, args.shipped)
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    from curiosity_replay.reproduce import FIGURES_DIR
    from curiosity_replay.results import atomic_write_bytes

    default = (paper_dir() / "REPRODUCTION.md" if args.profile != "smoke"
               else FIGURES_DIR / f"REPRODUCTION-{args.profile}.md")
    out = Path(args.out) if args.out else default
    atomic_write_bytes(out, text.encode())
    print(f"wrote {out}")
    return 0


