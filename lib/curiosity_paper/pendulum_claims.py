"""Claims (a)-(j): the paper's claims about Pendulum, one ``claim_*`` function each, read with the rules of
:mod:`curiosity_paper.verdicts`; and the Pendulum tables beside the paper's.

There is no (h), so that no key reads like Hopper's (h1)-(h6). How each claim is read:

* (c) is tested in the paper's words, per snapshot of Figs. 10 and 18 (:func:`snapshot_share_verdict`,
  :func:`combine_snapshots`): the claim is about every snapshot, so it fails when one snapshot refutes it.
  The recency table beside it is a labelled extra, not the claim.
* (f) is a conjunction of a count and a comparison: one HRBTS detection on any seed refutes "detects no
  task boundaries" (:func:`curiosity_paper.verdicts.detection_verdict`), and "do not beat FIFO or MTR" is
  tested against each baseline on its own (:func:`beats_table`).
* (g) also reads the detector controls ``prolonged_stationary`` (every detection is false) and
  ``prolonged_shifted`` (the detections must move with the change point) (:func:`control_verdict`),
  because detections that match the prolonged stream's change points do not show by themselves that the
  change caused them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from curiosity_paper.labels import buffer_label
from curiosity_paper.manifest import (
    LOCAL_RESULTS_DIR,
    REPO_DIR,
)
from curiosity_paper.verdicts import (
    FAILS,
    HOLDS,
    NOT_RUN,
    UNCLEAR,
    Claim,
    SettingRuns,
    best_is_separated,
    both_stats_evidence,
    boundary_detection,
    ci,
    detection_verdict,
    detector_replay,
    evenness_claim,
    first,
    fmt_ci,
    hcb_second,
    lacks,
    oracle_evenness,
    phase_claim,
    seed_count,
    segment_tasks,
    snapshot_evenness,
    stats_table,
    values_by_buffer,
)
from curiosity_paper.views import (
    scaled_detection_window,
    scaled_snapshot_times,
    synthetic_composition,
    task_labels,
)
from curiosity_replay import paths
from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.analysis import metrics
from curiosity_replay.analysis.stats import stratified_bootstrap_ci
from curiosity_replay.experiments.config import RunConfig, load_config, paper_dir
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import RunSpec
from curiosity_replay.tasks.schedules import CAPTION_SNAPSHOT_TIMES


def claim_a(pro: SettingRuns | None) -> Claim:
    """(a) HRBTS keeps the most even composition in the prolonged setting: the evenness of the non-FIFO
    part at T (and, as evidence, at the end of the dominant task), HRBTS first with its interval clear of
    every other buffer's (:func:`best_is_separated`). ``pro``: the prolonged runs, ``None`` if none exist."""
    c = Claim("a", "In the prolonged setting HRBTS keeps the most even buffer composition.")
    if pro is None or lacks(pro, PAPER_BUFFERS, c):
        return c
    T = pro.cfg.total_steps
    stats = snapshot_evenness(pro, T)
    c.verdict = best_is_separated(stats, "hrbts")
    c.runs.append(pro)
    c.evidence += [f"Evenness E = −Σ p ln p / ln K of the non-FIFO part at s = T = {T} (SPEC §7 item 6; 1 = "
                   "every task seen so far holds the same share):", "",
                   *stats_table(stats, "E at T", seeds=pro.seed_counts)]
    second = pro.cfg.schedule.change_points[-1]  # Fig. 10's middle snapshot: the end of the dominant task
    mid = snapshot_evenness(pro, second)
    if mid:
        c.evidence += ["", f"The same at s = {second}, the end of the dominant task (two tasks seen):", "",
                       *stats_table(mid, f"E at {second}", seeds=pro.seed_counts)]
    return c


def claim_b(pro: SettingRuns | None) -> Claim:
    """(b) HRB's composition is proportional to the time on each task: HRB's non-FIFO shares at T against
    each task's share of the T - C_f transitions offered to its reservoir; holds when the largest gap is
    below 0.03, fails above 0.08, inconclusive between."""
    c = Claim("b", "HRB's composition is proportional to the time spent on each task.")
    if pro is None or lacks(pro, ["hrb"], c):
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
    return {b: ci(v) for b, v in values_by_buffer(at, "share").items()}


def _caption_times(cfg: RunConfig) -> list[int]:
    return scaled_snapshot_times(cfg, CAPTION_SNAPSHOT_TIMES.get((cfg.env, cfg.setting, cfg.schedule_variant), ()))


def _claim_c_setting(runs: SettingRuns, setting: str, figure: str) -> tuple[list[str], list[str]]:
    """(per-snapshot verdicts, evidence lines) of claim (c) on one setting."""
    cfg = runs.cfg
    task = cfg.schedule.dominant_task
    first_seen = min(a for (a, _), t in zip(cfg.schedule.windows, segment_tasks(cfg), strict=True) if t == task)
    label = task_labels(cfg)[task]
    rows = [f"| s | {' | '.join(buffer_label(b) for b in PAPER_BUFFERS[1:])} | verdict at s |",
            "|---|" + "---|" * (len(PAPER_BUFFERS) - 1) + "---|"]
    verdicts = []
    for step in _caption_times(cfg):
        stats = _task_shares(runs, task, step)
        if step <= first_seen:
            v = f"not counted: {label} not yet seen"
        else:
            v = snapshot_share_verdict(stats)
            verdicts.append(v)
        cells = [fmt_ci(*stats[b], digits=3) if b in stats else "–" for b in PAPER_BUFFERS[1:]]
        rows.append(f"| {step} | {' | '.join(cells)} | {v} |")
    seeds = ", ".join(f"{buffer_label(b)} {n}" for b, n in runs.seed_counts.items() if b != "fifo")
    return verdicts, [f"{setting.capitalize()} ({figure}'s snapshot times, scaled by the profile): share of {label} "
                      f"in the non-FIFO part (MTR whole), mean over seeds [95 % CI] (seeds: {seeds}):", "", *rows]


def claim_c(pro: SettingRuns | None, freq: SettingRuns | None = None) -> Claim:
    """(c) :data:`CLAIM_C`, tested at every snapshot of Figs. 10 (``pro``) and 18 (``freq``) after the most
    exposed task is first seen, then combined (:func:`combine_snapshots`); the recency table is an extra."""
    c = Claim("c", CLAIM_C)
    verdicts: list[str] = []
    for runs, setting, figure in ((pro, "prolonged", "Fig. 10"), (freq, "frequent", "Fig. 18")):
        if runs is None:
            c.evidence += [f"{setting.capitalize()}: no runs yet.", ""]
            continue
        if lacks(runs, PAPER_BUFFERS[1:], c):
            continue
        v, lines = _claim_c_setting(runs, setting, figure)
        verdicts += v
        c.runs.append(runs)
        c.evidence += [*lines, ""]
    c.gated_by = PAPER_BUFFERS[1:]
    c.verdict = combine_snapshots(verdicts)
    c.evidence.append("Rule: at each snapshot after the task is first seen, MTR's share is the largest with its "
                      "interval clear of every other buffer's (holds), another buffer's is clearly larger (does "
                      "not hold), or neither; the claim holds when it holds at every snapshot and fails when it "
                      "fails at one.")
    if pro is not None and not lacks(pro, PAPER_BUFFERS[1:], Claim("", "")):
        c.evidence += ["", *recency_extra(pro)]
    return c


def recency_extra(pro: SettingRuns) -> list[str]:
    """Extra, not the paper's claim: the mean age of each buffer's transitions at T (lower = more recent)."""
    T = pro.cfg.total_steps
    comp = pro.comp[(pro.comp["step"] == T) & (pro.comp["buffer"] != "fifo")]
    weighted = comp.assign(w=comp["count"] * comp["mean_step"])
    ages = weighted.groupby(["buffer", "seed"], as_index=False)[["w", "count"]].sum()
    ages["age"] = T - ages["w"] / ages["count"]
    stats = {b: ci(v) for b, v in values_by_buffer(ages, "age").items()}
    order = best_is_separated(stats, "mtr", higher=False)
    return [f"Extra (recency, not the paper's words): mean age (T − mean `step`) of the whole buffer's "
            f"transitions at s = T = {T} in the prolonged setting, in env steps (lower = more recent; MTR the "
            f"most recent: {order}):", "", *stats_table(stats, "mean age", digits=0, seeds=pro.seed_counts)]


def claim_d(pro: SettingRuns | None) -> Claim:
    """(d) HRBTS forgets the initial task least: the phase-2 return on l = 1.0 (:func:`phase_claim`)."""
    return phase_claim(Claim("d", "In the prolonged setting HRBTS forgets the short initial task (l = 1.0) least by "
                                  "the end of phase 2 (paper, Table 5 phase 2, l = 1.0: HRBTS −368.8 vs −791.9 to "
                                  "−911.9)."), pro, [(2, 0, first("hrbts"), "HRBTS first")])


def claim_i(pro: SettingRuns | None) -> Claim:
    """(i) HCB keeps the second most even composition in the prolonged setting (paper §4.1 item 2: "HCB also
    maintains a better composition [...] but it falls behind HRBTS"): the evenness of the non-FIFO part at
    T, HRBTS above HCB and HCB above HRB, MTR and FIFO (:func:`~curiosity_paper.verdicts.hcb_second`)."""
    return evenness_claim("i", "In the prolonged setting HCB keeps the second most even buffer composition, behind "
                               "HRBTS and ahead of HRB, MTR and FIFO (paper §4.1 item 2).", pro, hcb_second)


def claim_j(pro: SettingRuns | None) -> Claim:
    """(j) HRB, partial to the most exposed task, learns it best (paper §4.1 item 4, "as seen in Figure 10 and
    Figure 11"): the phase-2 return on l = 1.4 (:func:`phase_claim`). The paper's own Table 5 does not show
    it (FIFO first, HRB fourth)."""
    return phase_claim(Claim("j", "In the prolonged setting HRB, partial to the most exposed task, learns l = 1.4 "
                                  "best (paper §4.1 item 4; its own Table 5 phase 2, l = 1.4, has FIFO −370.2, MTR "
                                  "−371.7, HCB −382.4, HRB −385.0, HRBTS −404.9)."), pro,
                       [(2, 1, first("hrb"), "HRB first")])


def claim_e(freq: SettingRuns | None) -> Claim:
    """(e) HCB keeps the most even composition and remembers l = 1.0 best in the frequent setting: both
    halves (evenness at T, Table 8's phase-3 return on l = 1.0) must hold, and either failing refutes it."""
    c = Claim("e", "In the frequent setting HCB keeps the most even composition and remembers l = 1.0 best.")
    if freq is None or lacks(freq, PAPER_BUFFERS, c):
        return c
    T = freq.cfg.total_steps
    even = snapshot_evenness(freq, T)
    ret, lines = both_stats_evidence(freq, 3, 0, first("hcb"))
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
    """(f) In the sine setting the curiosity buffers detect no boundaries (:func:`detection_verdict`) and do
    not beat FIFO or MTR on the final return (:func:`beats_table`, :func:`returns_verdict`), combined by
    :func:`combine_halves`; with detections, the checks of :func:`detector_replay` follow."""
    c = Claim("f", "In the sine setting the curiosity-based buffers detect no task boundaries and do not beat "
                   "FIFO or MTR.")
    if sine is None or lacks(sine, PAPER_BUFFERS, c):
        return c
    c.runs.append(sine)
    bounds = sine.bounds[sine.bounds["buffer"] == "hrbts"] if len(sine.bounds) else sine.bounds
    det_per_seed = {s: int((bounds["seed"] == s).sum()) if len(bounds) else 0 for s in sine.seeds_of("hrbts")}
    curve = metrics.eval_curve(sine.evals)
    last = sorted(curve["step"].unique())[-3:]
    final = curve[curve["step"].isin(last)].groupby(["buffer", "seed"], as_index=False)["return"].mean()
    stats = {b: ci(v) for b, v in values_by_buffer(final, "return").items()}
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
        c.evidence += ["", *detector_replay(sine)]
    return c


CONTROL_SETTINGS_G = ("prolonged_stationary", "prolonged_shifted")


#: A stationary stream with at least this many false detections per 100 000 steps makes a prolonged
#: "holds" inconclusive: the true-boundary rate of the prolonged setting is 2 per 150 000 steps (1.3).
FALSE_RATE_LIMIT = 1.0


SWEEP_COMMAND = ("python -m curiosity_replay sweep --env pendulum --setting {setting} --buffers hrbts --seeds 0 "
                 "--profile {profile} --workers 1 --results results --checkpoint-every 10000")


@dataclass
class ControlRuns:
    """The HRBTS runs of one detector control of claim (g) that exist: config, seeds, run ids, boundaries."""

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

    stores = [ResultsStore(where(shipped, paths.shipped_results_dir())),
              ResultsStore(where(results, LOCAL_RESULTS_DIR))]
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
    """(g) The detector finds the true boundaries of the prolonged setting: on the prolonged runs the rule of
    :func:`~curiosity_paper.verdicts.boundary_detection` (holds when every seed has recall 1 and precision
    >= 0.5, fails below a mean recall of 0.5); then the ``controls`` (:data:`CONTROL_SETTINGS_G`) may refute
    it or make it inconclusive (:func:`control_verdict`)."""
    c = Claim("g", "The detector finds the true boundaries in the prolonged setting.")
    if pro is None or lacks(pro, ["hrbts"], c):
        return c
    c.runs.append(pro)
    c.gated_by = ("hrbts",)
    cfg = pro.cfg
    window = scaled_detection_window(cfg)
    base, lines = boundary_detection(pro)
    c.evidence += [f"On the prolonged stream alone: {base}.", "", *lines]
    rates, follows, lines = _control_evidence(cfg, window, controls or {})
    c.verdict = control_verdict(base, rates, follows)
    c.evidence += lines
    return c


def _control_evidence(cfg: RunConfig, window: int, controls: Mapping[str, ControlRuns | None]
                      ) -> tuple[dict[int, float] | None, dict[int, bool] | None, list[str]]:
    lines = ["Controls (HRBTS, same profile): `prolonged_stationary` is the prolonged stream with no "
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
            lines += [f"- `{setting}` (T = {ctrl.cfg.total_steps}, {seed_count(len(ctrl.seeds))}; detections {det}): "
                      "false detections per 100 000 steps: "
                      + ", ".join(f"seed {s}: {r:.2f}" for s, r in rates.items()) + "."]
        else:
            follows = follows_shift(ctrl, cfg.schedule.change_points, window)
            lines += [f"- `{setting}` (true change points {list(ctrl.cfg.schedule.change_points[1:])}, "
                      f"{seed_count(len(ctrl.seeds))}; detections {det}): the detections follow the moved change "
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
        for window, task in zip(sched.windows, segment_tasks(cfg), strict=True):
            exposures.setdefault(task, []).append(window)
    forget = metrics.forgetting(runs.evals, exposures, T) if exposures else pd.DataFrame()
    even = (metrics.evenness_table(runs.comp, list(zip(sched.change_points, segment_tasks(cfg), strict=True)))
            if sched.change_points else pd.DataFrame())
    head = ["| buffer | seeds | final IQM [CI] | AUC [CI] |"]
    if len(forget):
        head[0] += " forgetting of l = 1.0 [CI] | mean forgetting |"
    if len(even):
        head[0] += " evenness at T |"
    lines = [head[0], "|" + "---|" * (head[0].count("|") - 1)]
    for b in [b for b in PAPER_BUFFERS if b in set(curve["buffer"])]:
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
            lines.append(f"| {setting} | {buffer_label(b)} ({seed_count(runs.seed_counts.get(b, 0))}) | "
                         f"{', '.join(f'{v:.3f}' for v in ours)} | "
                         f"{', '.join(f'{v:.3f}' for v in ref)} | {gap:.3f} |")
        if not runs.cfg.schedule.change_points:
            continue  # sine: no boundaries to tell an oracle
        notes.append(f"- {setting}: the oracle (HRBTS told the true boundaries, no learner) reaches evenness "
                     f"{oracle_evenness(runs.cfg):.3f} at T; HRBTS in the runs: "
                     + (fmt_ci(*snapshot_evenness(runs, T)['hrbts'], digits=3)
                        if "hrbts" in set(runs.index["buffer"]) else "no runs") + ".")
    return ["FIFO, HRB and MTR keep transitions by the task sequence and their own random numbers only, so "
            "their composition in a run must match the same buffer fed the schedule with no learner "
            "(different random numbers: gaps of about 0.01-0.02 are sampling noise). A larger gap would "
            "point to a bug in the runner's feed.", "", *lines, "", *notes]


def deviations_summary() -> list[str]:
    """One line naming the sections of ``paper/DEVIATIONS.md``, read from its headings (never a list kept here)."""
    path = paper_dir() / "DEVIATIONS.md"
    heads = [line.lstrip("# ").strip() for line in path.read_text().splitlines() if line.startswith("## ")]
    return [f"The runs follow `paper/DEVIATIONS.md` (sections: {'; '.join(heads)})."]

