"""The paper's two open problems of HRBTS (paper §5.1), measured in live runs beside the paper's HRBTS.

1. "The HRBTS buffer in its form requires a large amount of hyper-parameter tuning in order to find accurate
   task boundaries." HRBTS with the scale-free log-shift separator (``detector.kind = "logshift"``, one
   setting for every stream: :class:`curiosity_replay.algos.shift_detector.LogShiftDetector`) is trained
   beside the shipped HRBTS runs with the paper's SNR rule and its tuned (n, k, m), same seeds:
   (x1) on Pendulum prolonged it places every change point once and nothing else, on every seed;
   (x2) on Pendulum sine it detects fewer boundaries than the SNR rule (paired by seed, none more);
   (x3) on Pendulum prolonged the swap leaves what the runs show unchanged: the evenness at T and the
   mean return over the test tasks and the whole run are equivalent to the SNR HRBTS's within the seeds'
   noise (:func:`difference_verdict`).
2. "When a single task is encountered multiple times it would result in allocating multiple sub-buffers
   for a single task." HRBTS with task similarity (``detector.task_similarity = true``): (y1) on Pendulum frequent
   its evenness at T is above HRBTS's by more than the seeds' noise, the oracle's (HRBTS told the true
   boundaries) beside it; (y2) it ends with as many sub-reservoirs as true tasks (3) on every seed; (y3) on
   Pendulum prolonged, where no task recurs, every boundary it detects opens a sub-reservoir, as HRBTS's
   would (none is merged into an old one), on every seed, and its evenness at T is HRBTS's within noise.

Every claim is ``not evaluated`` until its runs exist, ``inconclusive`` with fewer than
:data:`~curiosity_paper.verdicts.MIN_SEEDS` paired seeds, and otherwise holds or does not by the rule stated.
The offline replay of every recorded stream (:mod:`curiosity_paper.separators`) comes first in the part.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from curiosity_paper.separators import MAX_LATENCY, goals, load_streams, render, run_detectors, score
from curiosity_paper.verdicts import FAILS, HOLDS, MIN_SEEDS, NOT_RUN, UNCLEAR, Claim, ci, fmt_ci, oracle_evenness
from curiosity_replay import paths
from curiosity_replay.algos.shift_detector import DEFAULT_ARL, threshold
from curiosity_replay.analysis import metrics
from curiosity_replay.experiments.config import RunConfig, load_config
from curiosity_replay.experiments.results import ResultsStore, StoredRun, run_id

#: The live variants of HRBTS: label -> the config overrides that make it.
LOGSHIFT: dict[str, Any] = {"detector.kind": "logshift"}
SIMILARITY: dict[str, Any] = {"detector.task_similarity": True}


@dataclass
class Arm:
    """The existing runs of one HRBTS configuration (the paper's, or a variant's overrides) at one setting.

    ``evals``, ``comp`` and ``detector`` are the runs' tables stacked, with columns ``buffer`` (= ``label``)
    and ``seed`` added; ``subreservoirs`` is each seed's sub-reservoir count after its last boundary and
    ``boundaries`` its number of decided boundaries (the boundaries table: one row per detection, with the
    count after its decision; with task similarity a run that ends inside a probe logs its last row with
    ``subreservoir = -1``, undecided, and the count without the probe: that row is not counted).
    """

    label: str
    cfg: RunConfig
    seeds: list[int] = field(default_factory=list)
    evals: pd.DataFrame = field(default_factory=pd.DataFrame)
    comp: pd.DataFrame = field(default_factory=pd.DataFrame)
    detector: pd.DataFrame = field(default_factory=pd.DataFrame)
    subreservoirs: dict[int, int] = field(default_factory=dict)
    boundaries: dict[int, int] = field(default_factory=dict)
    bounds: pd.DataFrame = field(default_factory=pd.DataFrame)


def _find(stores: Sequence[Path], rid: str) -> StoredRun | None:
    for root in stores:
        store = ResultsStore(root)
        if store.is_complete(rid):
            return store.load(rid)
    return None


def load_arm(setting: str, profile: str, seeds: Sequence[int], stores: Sequence[Path],
             overrides: Mapping[str, Any] | None = None, label: str = "hrbts", env: str = "pendulum") -> Arm:
    """The HRBTS runs of (``env``, ``setting``, ``profile``, ``overrides``) that one of ``stores`` holds.

    Raises:
        ValueError: an override that the configuration refuses (an option this checkout lacks).
    """
    cfg = load_config(env, setting, profile, dict(overrides) if overrides else None)
    as_dict = cfg.to_dict()
    arm = Arm(label, cfg)
    parts: dict[str, list[pd.DataFrame]] = {"eval": [], "composition": [], "detector": [], "boundaries": []}
    for seed in seeds:
        run = _find(stores, run_id(as_dict, "hrbts", int(seed)))
        if run is None:
            continue
        arm.seeds.append(int(seed))
        for name, frames in parts.items():
            frames.append(run.table(name).assign(buffer=label, seed=int(seed)))
        bounds = run.table("boundaries")
        arm.subreservoirs[int(seed)] = int(bounds["n_subreservoirs"].iloc[-1]) if len(bounds) else 1
        decided = bounds["subreservoir"] != -1 if "subreservoir" in bounds else np.ones(len(bounds), bool)
        arm.boundaries[int(seed)] = int(np.count_nonzero(decided))
    if arm.seeds:
        arm.evals, arm.comp, arm.detector, arm.bounds = (pd.concat(parts[k], ignore_index=True) for k in parts)
    return arm


def evenness_at_t(arm: Arm) -> dict[int, float]:
    """Per seed, the evenness of the non-FIFO part at T (SPEC §7 item 6) against the true segments."""
    sched = arm.cfg.schedule
    if not sched.change_points:  # sine: no segments to be even over
        return {}
    pairs = list(zip(sched.change_points, sched.segment_tasks, strict=True))  # type: ignore[attr-defined]
    even = metrics.evenness_table(arm.comp, pairs, view="non_fifo")
    at = even[even["step"] == arm.cfg.total_steps]
    return {int(s): float(e) for s, e in zip(at["seed"], at["evenness"], strict=True)}


def mean_return(arm: Arm) -> dict[int, float]:
    """Per seed, the mean evaluation return over the three test tasks and every evaluation of the run."""
    curve = metrics.eval_curve(arm.evals)
    return {int(s): float(g["return"].mean()) for s, g in curve.groupby("seed")}


def detections(arm: Arm) -> dict[int, dict[str, Any]]:
    """Per seed, :func:`curiosity_paper.separators.score` of the run's recorded boundaries (the triggering
    transitions' steps) against the schedule's change points after step 0."""
    cps = [int(c) for c in arm.cfg.schedule.change_points if int(c) > 0]
    out = {}
    for seed, g in arm.detector.groupby("seed"):
        steps = g.loc[g["boundary"].to_numpy(bool), "step"].astype(int).tolist()
        out[int(seed)] = score(steps, cps, len(g))
    return out


def paired(a: Mapping[int, float], b: Mapping[int, float]) -> np.ndarray:
    """``a[s] - b[s]`` over the seeds both hold, in seed order."""
    return np.array([a[s] - b[s] for s in sorted(set(a) & set(b))], dtype=np.float64)


def seed_noise(values: Mapping[int, float]) -> float | None:
    """The noise margin of a measure: twice its seed-to-seed standard deviation in the paper's arm (two
    seeds of one arm differ by up to about 1.96·√2 ≈ 2.8 standard deviations 95 % of the time, so a
    difference of means within 2 is what seeds alone produce); ``None`` with fewer than 2 seeds."""
    v = np.array(list(values.values()), dtype=np.float64)
    v = v[np.isfinite(v)]
    return 2.0 * float(np.std(v, ddof=1)) if len(v) >= 2 else None


def difference_verdict(diff: np.ndarray, want: str, margin: float | None) -> tuple[str, str]:
    """(verdict, evidence line) for paired differences (live − paper, one per seed) against the noise
    ``margin`` (:func:`seed_noise`), read on the 95 % interval [lo, hi] of their mean (:func:`ci`):

    * ``want="zero"`` (an equivalence, a two one-sided reading): holds when [lo, hi] lies inside
      [−margin, margin]; does not hold when it lies wholly outside (a difference beyond the seeds' noise);
      inconclusive otherwise.
    * ``want="positive"`` (an improvement): holds when lo > margin (better by more than the noise on every
      resample); does not hold when hi ≤ 0 (no resample improves); inconclusive otherwise.

    Fewer than :data:`~curiosity_paper.verdicts.MIN_SEEDS` paired seeds, or no margin, is inconclusive.
    """
    diff = diff[np.isfinite(diff)]
    if len(diff) == 0:
        return NOT_RUN, "no paired seeds"
    m, lo, hi = ci(diff)  # three significant digits: an evenness near 1 differs in the fourth decimal
    text = f"paired difference over {len(diff)} seeds: {m:.3g} [{lo:.3g}, {hi:.3g}]"
    if margin is not None:
        text += f", noise margin ±{margin:.3g}"
    if len(diff) < MIN_SEEDS or margin is None:
        return UNCLEAR, text
    if want == "zero":
        if -margin <= lo and hi <= margin:
            return HOLDS, text
        return (FAILS if lo > margin or hi < -margin else UNCLEAR), text
    return (HOLDS if lo > margin else FAILS if hi <= 0 else UNCLEAR), text


def _ci_text(values: Mapping[int, float], digits: int) -> str:
    """``mean [lo, hi]`` over the finite values, or ``–`` without one."""
    v = [x for x in values.values() if np.isfinite(x)]
    return fmt_ci(*ci(v), digits=digits) if v else "–"


def _per_seed_table(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header),
            *("| " + " | ".join(map(str, r)) + " |" for r in rows)]


def count_verdict(failed: bool, n_seeds: int) -> str:
    """A verdict on counts (detections, sub-reservoirs): one failing seed refutes the claim, and it holds once
    :data:`MIN_SEEDS` seeds agree (inconclusive on fewer)."""
    return FAILS if failed else HOLDS if n_seeds >= MIN_SEEDS else UNCLEAR


def _lacks(claim: Claim, *arms: Arm) -> bool:
    """True (and the claim says which) when an arm has no run: the claim is not evaluated."""
    absent = [a.label for a in arms if not a.seeds]
    if absent:
        claim.evidence.append(f"Not evaluated: no runs yet of {', '.join(absent)}.")
    return bool(absent)


def claim_x1(live: Arm, paper: Arm) -> Claim:
    """(x1) Every change point of Pendulum prolonged found once, nothing else, on every seed."""
    c = Claim("x1", "Live, HRBTS with the log-shift separator places every change point of Pendulum prolonged "
                    "once and no other boundary, on every seed.")
    if _lacks(c, live, paper):
        return c
    ours, theirs = detections(live), detections(paper)
    exact = [s for s, r in ours.items() if r["recall"] == 1 and r["precision"] == 1]
    c.verdict = count_verdict(len(exact) < len(ours), len(ours))
    rows = [(s, theirs.get(s, {}).get("detections", "–"), ours[s]["detections"], f"{ours[s]['true']} / "
             f"{ours[s]['change_points']}", ours[s]["worst_latency"], theirs.get(s, {}).get("worst_latency", "–"))
            for s in sorted(ours)]
    c.evidence += [f"Exact on {len(exact)} of {len(ours)} seeds (true = first detection within 2 000 steps of a "
                   "change point):", "", *_per_seed_table(
                       ("seed", "SNR detections", "log-shift detections", "log-shift true / change points",
                        "log-shift worst latency", "SNR worst latency"), rows)]
    return c


def claim_x2(live: Arm, paper: Arm) -> Claim:
    """(x2) Fewer detections than the SNR rule on Pendulum sine: fewer in total, none more on a seed."""
    c = Claim("x2", "Live on Pendulum sine, HRBTS with the log-shift separator detects fewer task boundaries "
                    "than with the paper's SNR rule (paired by seed: fewer in total, more on none).")
    if _lacks(c, live, paper):
        return c
    ours, theirs = detections(live), detections(paper)
    both = sorted(set(ours) & set(theirs))
    more = [s for s in both if ours[s]["detections"] > theirs[s]["detections"]]
    total_ours = sum(ours[s]["detections"] for s in both)
    total_theirs = sum(theirs[s]["detections"] for s in both)
    c.verdict = count_verdict(bool(more) or total_ours >= total_theirs, len(both)) if both else NOT_RUN
    c.evidence += [f"Detections over {len(both)} paired seeds: log-shift {total_ours}, SNR {total_theirs}:", "",
                   *_per_seed_table(("seed", "SNR", "log-shift"),
                                    [(s, theirs[s]["detections"], ours[s]["detections"]) for s in both])]
    return c


def claim_x3(live: Arm, paper: Arm) -> Claim:
    """(x3) On prolonged, evenness at T and the mean return unchanged within the seeds' spread."""
    c = Claim("x3", "Live on Pendulum prolonged, swapping the SNR rule for the log-shift separator leaves "
                    "the evenness at T and the mean return over the test tasks unchanged (equivalent within "
                    "the seeds' noise).")
    if _lacks(c, live, paper):
        return c
    verdicts = []
    for what, measure, digits in (("evenness at T", evenness_at_t, 5), ("mean return", mean_return, 1)):
        a, b = measure(live), measure(paper)
        verdict, line = difference_verdict(paired(a, b), "zero", seed_noise(b))
        verdicts.append(verdict)
        c.evidence.append(f"- {what}: log-shift {_ci_text(a, digits)}, SNR {_ci_text(b, digits)}; {line} "
                          f"({verdict}).")
    c.verdict = FAILS if FAILS in verdicts else HOLDS if all(v == HOLDS for v in verdicts) else UNCLEAR
    return c


def claim_y1(live: Arm, paper: Arm) -> Claim:
    """(y1) Frequent: task similarity lifts HRBTS's evenness at T (the oracle's beside it)."""
    c = Claim("y1", "Live on Pendulum frequent, HRBTS with task similarity keeps a more even composition at T "
                    "than HRBTS (by more than the seeds' noise), towards the oracle's.")
    if _lacks(c, live, paper):
        return c
    a, b = evenness_at_t(live), evenness_at_t(paper)
    c.verdict, line = difference_verdict(paired(a, b), "positive", seed_noise(b))
    oracle_even = oracle_evenness(paper.cfg)
    c.evidence += [f"- evenness at T: with similarity {_ci_text(a, 3)}, HRBTS {_ci_text(b, 3)}, oracle "
                   f"{oracle_even:.3f}; {line}.", "",
                   "Return on the first task (l = 1.0) in Table 8's phases (whole-window mean over seeds [95 % CI]):",
                   "", *first_task_phases(live, paper)]
    return c


def phase_means(arm: Arm, eval_task: int = 0) -> list[dict[int, float]]:
    """Per phase of the schedule (Tables 5-9: [start, end)), per seed, the mean evaluation return on
    ``eval_task`` over the evaluations inside the phase (the whole-window statistic of the report)."""
    curve = metrics.eval_curve(arm.evals)
    curve = curve[curve["eval_task"] == eval_task]
    out = []
    for start, end, _ in arm.cfg.schedule.phases:
        inside = curve[(curve["step"] >= start) & (curve["step"] < end)]
        out.append({int(s): float(g["return"].mean()) for s, g in inside.groupby("seed")})
    return out


def first_task_phases(live: Arm, paper: Arm) -> list[str]:
    """A Markdown table: per phase, both arms' return on the first task (mean [95 % CI] over seeds)."""
    rows = [(i, f"[{start}, {end})", _ci_text(ours, 1), _ci_text(theirs, 1))
            for i, ((start, end, _), ours, theirs) in enumerate(
                zip(paper.cfg.schedule.phases, phase_means(live), phase_means(paper), strict=True), start=1)]
    return _per_seed_table(("phase", "steps", live.label, paper.label), rows)


def assignments(arm: Arm) -> pd.DataFrame:
    """Per seed and decided boundary of a task-similarity arm: the true task there, where its data went, and
    what that was. A sub-reservoir's task is the true task at the boundary that opened it (sub-reservoir 0:
    the first task); a boundary's, the task at its triggering transition. ``decision`` is ``false alarm``
    (no change point since the previous boundary, and the data stayed in the sub-reservoir in use),
    ``returned`` (to a sub-reservoir of its task), ``new task`` (a new one, its task not held), ``new, task
    held`` (a new one for a task already held: what task similarity is to avoid) or ``merged`` (into
    another task's).

    Columns: seed, step, task (its value), subreservoir, decision.
    """
    sched, rows = arm.cfg.schedule, []
    changes = np.array([c for c in sched.change_points if c > 0])
    for seed, g in arm.bounds.groupby("seed"):
        owner, current, last = {0: sched.value(0)}, 0, 0
        # The paper's HRBTS logs no target: each boundary opens the next sub-reservoir.
        logged = "subreservoir" in g and bool(g["subreservoir"].notna().all())
        targets = g["subreservoir"] if logged else g["n_subreservoirs"] - 1
        for step, target in zip(g["step"].astype(int), targets.astype(int), strict=True):
            if target == -1:  # the probe the run ended in: undecided
                continue
            task = sched.value(step)
            if target not in owner:
                decision = "new, task held" if task in owner.values() else "new task"
                owner[target] = task
            elif owner[target] != task:
                decision = "merged"
            else:
                quiet = not np.any((changes > last) & (changes <= step))
                decision = "false alarm" if quiet and target == current else "returned"
            rows.append((int(seed), step, task, target, decision))
            current, last = target, step
    return pd.DataFrame(rows, columns=["seed", "step", "task", "subreservoir", "decision"])


def owner_shares(arm: Arm, table: pd.DataFrame | None = None) -> dict[int, dict[int, float]]:
    """Per seed, per sub-reservoir at T: the share of its items that belong to the task it was opened for (the
    true task at the boundary that opened it, :func:`assignments`; sub-reservoir 0: the first task). A
    boundary that is not detected (on frequent, the returns to the dominant task) lowers it: the data after
    it go on filling the sub-reservoir in use. ``table``: :func:`assignments` of ``arm``, where already made."""
    if arm.comp.empty:
        return {}
    sched = arm.cfg.schedule
    table = assignments(arm) if table is None else table
    values = list(sched.test_values)
    at_t = arm.comp[arm.comp["step"] == arm.cfg.total_steps]
    out: dict[int, dict[int, float]] = {}
    for seed, comp in at_t.groupby("seed"):
        opened = table[(table["seed"] == seed) & table["decision"].str.startswith("new")]
        owner = {0: sched.value(0), **dict(zip(opened["subreservoir"], opened["task"], strict=True))}
        shares = {}
        for j, task in sorted(owner.items()):
            part = comp[comp["part"] == f"sub{j}"]
            if part["count"].sum():
                own = part.loc[part["task"] == values.index(task), "count"].sum()
                shares[int(j)] = float(own / part["count"].sum())
        out[int(seed)] = shares
    return out


def assignment_lines(arm: Arm) -> list[str]:
    """The counts of :func:`assignments` per decision, then its rows, as Markdown."""
    table = assignments(arm)
    counts = table["decision"].value_counts()
    order = ("false alarm", "returned", "new task", "new, task held", "merged")
    summary = ", ".join(f"{name} {int(counts.get(name, 0))}" for name in order)
    rows = [(r.seed, f"{r.step:,}", f"{r.task:.1f}", r.subreservoir, r.decision) for r in table.itertuples()]
    shares = [(seed, ", ".join(f"sub{j} {s:.2f}" for j, s in by_sub.items()))
              for seed, by_sub in sorted(owner_shares(arm, table).items())]
    return [f"Where each detected boundary's data went (over {len(arm.seeds)} seeds: {summary}; a boundary's "
            "task is the true task at its triggering transition):", "",
            *_per_seed_table(("seed", "step", "true task", "sub-reservoir", "decision"), rows), "",
            "Share of each sub-reservoir's items at T that belong to the task it was opened for (an undetected "
            "boundary leaves the data after it in the sub-reservoir in use):", "",
            *_per_seed_table(("seed", "owner's share per sub-reservoir"), shares)]


def claim_y2(live: Arm, paper: Arm | None = None) -> Claim:
    """(y2) Frequent: as many sub-reservoirs as true tasks at the end, on every seed (``paper``'s counts, the
    paper's HRBTS of the same seeds, beside them; they do not enter the verdict)."""
    c = Claim("y2", "Live on Pendulum frequent, HRBTS with task similarity ends with one sub-reservoir per "
                    "true task (3) on every seed.")
    if _lacks(c, live):
        return c
    true_tasks = len(set(live.cfg.schedule.segment_tasks))  # type: ignore[attr-defined]
    counts = live.subreservoirs
    c.verdict = count_verdict(any(n != true_tasks for n in counts.values()), len(counts))
    theirs = paper.subreservoirs if paper is not None else {}
    c.evidence += [f"Sub-reservoirs at T per seed against {true_tasks} true tasks:", "",
                   *_per_seed_table(("seed", "sub-reservoirs", "HRBTS (SNR, no similarity) sub-reservoirs"),
                                    [(s, n, theirs.get(s, "–")) for s, n in sorted(counts.items())]), "",
                   *assignment_lines(live)]
    return c


def claim_y3(live: Arm, paper: Arm) -> Claim:
    """(y3) Prolonged: every detected boundary opens a sub-reservoir (none merged), evenness at T within noise."""
    c = Claim("y3", "Live on Pendulum prolonged, where no task recurs, HRBTS with task similarity opens a "
                    "sub-reservoir at every boundary it detects, as HRBTS does, on every seed, and keeps HRBTS's "
                    "evenness at T (equivalent within the seeds' noise).")
    if _lacks(c, live, paper):
        return c
    merged = [s for s in live.seeds if live.subreservoirs[s] != live.boundaries[s] + 1]
    b = evenness_at_t(paper)
    verdict, line = difference_verdict(paired(evenness_at_t(live), b), "zero", seed_noise(b))
    c.verdict = FAILS if merged or verdict == FAILS else verdict
    c.evidence += [f"- seeds where a boundary returned to an old sub-reservoir: {merged or 'none'}.",
                   f"- evenness at T: {line} ({verdict}).", "",
                   *_per_seed_table(("seed", "detected boundaries", "sub-reservoirs at T",
                                     "HRBTS (SNR) sub-reservoirs at T"),
                                    [(s, live.boundaries[s], live.subreservoirs[s],
                                      paper.subreservoirs.get(s, "–")) for s in live.seeds])]
    return c


def result_stores(results: str | Path | None = None, shipped: str | Path | None = None) -> list[Path]:
    """The folders the part reads, shipped first: ``shipped`` (default ``paper/results/``) and ``results``
    (default the local cache); relative paths are taken from the checkout root."""
    return [paths.resolve(shipped) if shipped is not None else paths.shipped_results_dir(),
            paths.resolve(results) if results is not None else paths.results_dir()]


def offline_table(stores: Sequence[Path]) -> list[str]:
    """The replay of every recorded HRBTS stream in ``stores`` (:mod:`curiosity_paper.separators`) as
    Markdown, with the goals of the scale-free separator; what ``python -m benchmarks detectors`` prints."""
    streams, seen = [], set()
    for root in (Path(r) for r in stores):
        for s in load_streams(root) if root.is_dir() else []:
            if s["run_id"] not in seen:  # a run in two stores is one stream
                seen.add(s["run_id"])
                streams.append(s)
    if not streams:
        return ["No HRBTS run with a detector trace yet."]
    result = run_detectors(streams, DEFAULT_ARL, MAX_LATENCY)
    result.update({"arl": DEFAULT_ARL, "threshold": threshold(DEFAULT_ARL), "max_latency": MAX_LATENCY})
    result["goals"] = goals(result["rows"])
    return render(result).splitlines()


def open_problem_claims(profile: str, seeds: Sequence[int], stores: Sequence[Path]) -> list[Claim]:
    """Claims (x1)-(x3) and (y1)-(y3) at ``profile`` from the runs in ``stores`` (the first holding a run wins)."""
    def arm(setting: str, overrides: Mapping[str, Any] | None, label: str) -> Arm | None:
        try:
            return load_arm(setting, profile, seeds, stores, overrides, label)
        except ValueError:  # an option this checkout does not have: its claims are not evaluated
            return None

    paper = {s: load_arm(s, profile, seeds, stores) for s in ("prolonged", "frequent", "sine")}
    shift = {s: arm(s, LOGSHIFT, "hrbts (log-shift)") for s in ("prolonged", "sine")}
    similar = {s: arm(s, SIMILARITY, "hrbts (task similarity)") for s in ("prolonged", "frequent")}
    empty = {s: Arm("hrbts (task similarity)", paper[s].cfg) for s in similar}
    sim = {s: similar[s] or empty[s] for s in similar}
    shift_p = shift["prolonged"] or Arm("hrbts (log-shift)", paper["prolonged"].cfg)
    shift_s = shift["sine"] or Arm("hrbts (log-shift)", paper["sine"].cfg)
    return [claim_x1(shift_p, paper["prolonged"]), claim_x2(shift_s, paper["sine"]),
            claim_x3(shift_p, paper["prolonged"]), claim_y1(sim["frequent"], paper["frequent"]),
            claim_y2(sim["frequent"], paper["frequent"]), claim_y3(sim["prolonged"], paper["prolonged"])]


def part_sections(scales: Sequence[tuple[str, list[Claim]]], stores: Sequence[Path]) -> list[str]:
    """The report's part on the open problems: the offline replay, then each scale's live claims."""
    out = ["## Beyond the paper: the two open problems of HRBTS (paper §5.1)", "",
           "The paper leaves two problems of HRBTS open: its separator needs (n, k, m) tuned per environment, and "
           "a task that recurs opens a sub-reservoir per visit. The log-shift separator "
           "(`detector.kind = \"logshift\"`, one setting for every stream) and task similarity "
           "(`detector.task_similarity = true`) are this project's attempts at them, measured first offline, on every "
           "recorded curiosity stream "
           "(`python -m benchmarks detectors` prints the same table), then in live runs beside HRBTS. A live run "
           "is paired with the HRBTS run of its seed; the two share a trajectory until the first detection only "
           "where both were trained on the same CPU (bits differ between CPUs; each `run.json` records its commit "
           "and, for newer runs, its CPU), so the difference rules weigh a pair against the seeds' noise, not "
           "against zero.", "",
           "### Offline: every recorded stream through both separators", "", *offline_table(stores), ""]
    for i, first in enumerate(scales[0][1] if scales else []):
        out += [f"### ({first.key}) {first.text}", ""]
        for profile, claims in scales:
            out += [f"#### At the `{profile}` profile: **{claims[i].verdict}**", "",
                    *(claims[i].evidence or ["No runs yet."]), ""]
    return out
