"""The paper's claims about Hopper, Walker2d and Meta-World, each a rule whose verdict can come out either way.

Claims (a)-(j) of :mod:`curiosity_paper.pendulum_claims` are about Pendulum. The paper (paper §4, Figs. 11-25) makes
further claims about the other three environments; each is written here as a testable claim, read with the
rules of the Pendulum claims (:func:`curiosity_paper.verdicts.best_is_separated`: the claimed buffer first
with its 95 % interval clear of the others' holds, another buffer clear above it does not hold, anything else
is inconclusive; a claim of two halves holds when both hold and fails when either fails):

* Hopper prolonged (Figs. 11, 13, Table 6): (h1) HRBTS keeps the most even composition at T; (h2) HRBTS
  forgets the short initial task p = 0.75 least (whole-window mean of phase 2 on p = 0.75); (h3) FIFO or MTR
  learns the last task p = 8.75 best (phase 3); (h4) HRBTS's detector finds both change points; (h5) HRB
  learns the most exposed task p = 4.75 best (phase 2); (h6) HCB keeps the second most even composition.
* Walker2d prolonged (Figs. 16, 17, Table 7): (w1) HRBTS keeps the most even composition at T; (w2) FIFO
  learns the later short tasks best and HRB worst (phase 2 on p = 7.4 and phase 3 on p = 13.4); (w3) HRBTS's
  detector finds both change points; (w4) HRBTS and HCB both keep more even compositions than the others.
* Meta-World prolonged (Figs. 14, 15): (m1) HRBTS keeps the most even composition at T; (m2) HRBTS forgets
  the short initial task reach least (phase-2 mean return on reach); (m3) HRBTS's detector finds both change
  points; (m4) HCB keeps the second most even composition.
* Hopper frequent (Figs. 19, 21, Table 9, paper §4.2): (hf1) HCB does not keep the most even composition at T
  (unlike Pendulum's (e)); (hf2) HRBTS detects no task boundary (a count: one detection on one seed refutes
  it); (hf3) after the short task p = 0.75, FIFO does worst on it (phase 2, lowest return on p = 0.75: a
  level, which forgetting and learning less both lower).
* Hopper sine (Fig. 25, paper §4.3): (hs1) FIFO or MTR has the best return averaged over the three test tasks
  and the whole run; (hs2) HRBTS detects no task boundary (a count, as (hf2)).

(h4), (w3) and (m3) are the task separation that HRBTS's even composition rests on (paper §4.1 item 1:
HRBTS "was able to take advantage of task separation labels", said of Pendulum and Hopper; paper §2.2: one
sub-reservoir per detected task), read with claim (g)'s rule (:func:`curiosity_paper.verdicts.boundary_detection`)
on the live detections. (w3), (m3) and (m4) carry paper §4.1's summary of the Pendulum and Hopper runs over to the
other two environments, and their text says so.

A claim whose runs do not exist is ``not evaluated``; one seed per buffer gives ``inconclusive`` (the seed
gate of the Pendulum claims).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from curiosity_paper.labels import env_label
from curiosity_paper.verdicts import (
    Claim,
    SettingRuns,
    ahead,
    both,
    boundary_detection,
    ci,
    detection_verdict,
    detector_replay,
    evenness_claim,
    first,
    gate_on_seeds,
    group_verdict,
    hcb_second,
    lacks,
    load_setting,
    not_first,
    phase_claim,
    phase_table_with_ci,
    stats_table,
)
from curiosity_replay.algos.buffers import PAPER_BUFFERS
from curiosity_replay.analysis import metrics

#: The buffers that the paper credits with learning new tasks (Figs. 13, 14, 25).
LEARNERS = ("fifo", "mtr")


#: (h6), (m4): paper §4.1 item 2, "HCB also maintains a better composition [...] but it falls behind HRBTS",
#: said of the Pendulum and Hopper runs (Figs. 10, 11); ``source`` says where each claim takes it from.
HCB_SECOND = ("{part}: HCB keeps the second most even buffer composition, behind HRBTS and ahead of HRB, MTR and "
              "FIFO ({source}).")


def _detection_claim(key: str, part: str, runs: SettingRuns | None, source: str = "paper §4.1 item 1") -> Claim:
    """HRBTS's live detections against the change points (:func:`boundary_detection`, claim (g)'s rule), gated
    on HRBTS's seeds; ``part`` names the environment and setting, ``source`` where the paper says it."""
    c = Claim(key, f"{part}: HRBTS's detector finds both task boundaries, the task separation its even "
                   f"composition rests on ({source}).")
    if runs is None or lacks(runs, ["hrbts"], c):
        return c
    c.runs.append(runs)
    c.gated_by = ("hrbts",)
    c.verdict, c.evidence = boundary_detection(runs)
    if runs.ctx is not None:  # also without detections: how close the window's σ came to 1/m
        c.evidence += detector_replay(runs)
    c.evidence += acts_as_hrb(runs)
    return c


def acts_as_hrb(runs: SettingRuns) -> list[str]:
    """A check on the implementation: an HRBTS run that detected no boundary is HRB (SPEC §3.8, paper §4.4),
    so its evaluation returns equal those of HRB's run of the same seed, value for value; ``[]`` where no
    seed has both runs without an HRBTS detection."""
    detecting = set(runs.bounds.loc[runs.bounds["buffer"] == "hrbts", "seed"]) if len(runs.bounds) else set()
    seeds = sorted(set(runs.seeds_of("hrbts")) & set(runs.seeds_of("hrb")) - detecting)
    if not seeds:
        return []
    cols = ["seed", "step", "eval_task", "return"]

    def curve(buffer: str) -> pd.DataFrame:
        own = runs.evals[(runs.evals["buffer"] == buffer) & runs.evals["seed"].isin(seeds)]
        return own[cols].sort_values(cols[:3]).reset_index(drop=True)

    same = curve("hrbts").equals(curve("hrb"))
    verdict = ("equal HRB's value for value, as they must" if same else
               "differ from HRB's: suspect the buffers, since HRBTS without a boundary is HRB")
    return ["", f"HRBTS detected no boundary on seed {', '.join(map(str, seeds))}: its evaluation returns there "
            f"{verdict} (HRBTS without its detector is HRB, SPEC §3.8)."]


def claims_hopper_prolonged(runs: SettingRuns | None) -> list[Claim]:
    """(h1)-(h6), Figs. 11 and 13, Table 6."""
    return [
        evenness_claim("h1", "Hopper prolonged: HRBTS keeps the most even buffer composition (Fig. 11).", runs),
        phase_claim(Claim("h2", "Hopper prolonged: HRBTS forgets the short initial task p = 0.75 least (Fig. 13; "
                                "Table 6 phase 2, p = 0.75: HRBTS 464.1 vs 233.5 to 374.3)."), runs,
                    [(2, 0, first("hrbts"), "HRBTS first")]),
        phase_claim(Claim("h3", "Hopper prolonged: FIFO or MTR learns the last task p = 8.75 best (Fig. 13; Table 6 "
                                "phase 3, p = 8.75: MTR 1015.5, FIFO 586.0, the others 147.7 to 336.4)."), runs,
                    [(3, 2, lambda s: group_verdict(s, LEARNERS), "FIFO or MTR first")]),
        _detection_claim("h4", "Hopper prolonged", runs),
        phase_claim(Claim("h5", "Hopper prolonged: HRB, partial to the most exposed task, learns p = 4.75 best "
                                "(paper §4.1 item 4; Table 6 phase 2, p = 4.75: HRB 1419.2 vs 438.9 to 1235.4)."),
                    runs, [(2, 1, first("hrb"), "HRB first")]),
        evenness_claim("h6", HCB_SECOND.format(part="Hopper prolonged", source="Fig. 11; paper §4.1 item 2"),
                        runs, hcb_second),
    ]


def claims_walker_prolonged(runs: SettingRuns | None) -> list[Claim]:
    """(w1)-(w4), Figs. 16 and 17, Table 7."""
    def fifo_best_hrb_worst(stats: Mapping[str, tuple[float, float, float]]) -> str:
        return both(first("fifo")(stats), first("hrb", higher=False)(stats))

    return [
        evenness_claim("w1", "Walker2d prolonged: HRBTS keeps the most even buffer composition (Fig. 16).", runs),
        phase_claim(Claim("w2", "Walker2d prolonged: FIFO learns the later short tasks best and HRB worst "
                                "(Fig. 17)."),
                    runs, [(2, 1, fifo_best_hrb_worst, "FIFO first, HRB last"),
                           (3, 2, fifo_best_hrb_worst, "FIFO first, HRB last")]),
        _detection_claim("w3", "Walker2d prolonged", runs, "paper §4.1 item 1 says it of Pendulum and Hopper"),
        evenness_claim("w4", "Walker2d prolonged: HRBTS and HCB both keep a more even buffer composition than HRB, "
                              "MTR and FIFO (Fig. 16; paper §4.1, the Walker2d experiment's item 1).", runs,
                        lambda s: ahead(s, ("hrbts", "hcb"), ("hrb", "mtr", "fifo"))),
    ]


def claims_metaworld_prolonged(runs: SettingRuns | None) -> list[Claim]:
    """(m1)-(m4), Figs. 14 and 15."""
    return [
        evenness_claim("m1", "Meta-World prolonged: HRBTS keeps the most even buffer composition (Fig. 15).", runs),
        phase_claim(Claim("m2", "Meta-World prolonged: HRBTS forgets the short initial task reach least "
                                "(Fig. 14)."),
                    runs, [(2, 0, first("hrbts"), "HRBTS first")]),
        _detection_claim("m3", "Meta-World prolonged", runs, "paper §4.1 item 1 says it of Pendulum and Hopper"),
        evenness_claim("m4", HCB_SECOND.format(
            part="Meta-World prolonged", source="Fig. 15; paper §4.1 item 2 says it of Pendulum and Hopper"),
            runs, hcb_second),
    ]


def _no_detection_claim(key: str, text: str, runs: SettingRuns | None) -> Claim:
    """"HRBTS detects no task boundary": a count (:func:`detection_verdict`), so one detection on one seed
    refutes it; with detections, the replay of :func:`detector_replay` follows."""
    c = Claim(key, text)
    c.count_based = True
    if runs is None or lacks(runs, ["hrbts"], c):
        return c
    b = runs.bounds
    per_seed = {int(s): int(((b["buffer"] == "hrbts") & (b["seed"] == s)).sum()) if len(b) else 0
                for s in runs.seeds_of("hrbts")}
    c.verdict = detection_verdict(per_seed)
    c.runs.append(runs)
    c.evidence.append("HRBTS detections per seed: " + ", ".join(f"seed {s}: {n}" for s, n in per_seed.items()))
    if runs.ctx is not None and any(per_seed.values()):
        c.evidence += ["", *detector_replay(runs)]
    return c


def claims_hopper_frequent(runs: SettingRuns | None) -> list[Claim]:
    """(hf1)-(hf3), Figs. 19 and 21, Table 9 and paper §4.2."""
    return [evenness_claim("hf1", "Hopper frequent: HCB does not keep the most even buffer composition (Fig. 19; "
                                   "unlike Pendulum's (e)).", runs, not_first("hcb")),
            _no_detection_claim("hf2", "Hopper frequent: HRBTS detects no task boundary (paper §4.2), so it acts as "
                                       "HRB.", runs),
            phase_claim(Claim("hf3", "Hopper frequent: after the short task p = 0.75, FIFO does worst on it "
                                     "(Fig. 21: FIFO \"showed tendency to forget sooner\"; Table 9 phase 2, "
                                     "p = 0.75: FIFO 42.7 vs 65.8 to 105.5, though FIFO is lowest in phase 1 too, "
                                     "44.3 vs 50.1 to 78.2)."),
                        runs, [(2, 0, first("fifo", higher=False), "FIFO last")])]


def claims_hopper_sine(runs: SettingRuns | None) -> list[Claim]:
    """(hs1), Fig. 25: the whole-run return averaged over the three test tasks; (hs2), paper §4.3 item 1."""
    c = Claim("hs1", "Hopper sine: FIFO or MTR does best on average over the three test tasks (Fig. 25).")
    hs2 = _no_detection_claim("hs2", "Hopper sine: HRBTS detects no task boundary and acts as HRB (paper §4.3 "
                                     "item 1; Pendulum's is the first half of (f)).", runs)
    if runs is None or lacks(runs, PAPER_BUFFERS, c):
        return [c, hs2]
    curve = metrics.eval_curve(runs.evals)
    per_run = curve.groupby(["buffer", "seed"], as_index=False)["return"].mean()
    stats = {b: ci(g.sort_values("seed")["return"].to_numpy(float)) for b, g in per_run.groupby("buffer")}
    c.verdict = group_verdict(stats, LEARNERS)
    c.runs.append(runs)
    c.evidence += ["Return averaged over the three test tasks and every evaluation of the run:", "",
                   *stats_table(stats, "task-average return", digits=1, seeds=runs.seed_counts)]
    return [c, hs2]


@dataclass(frozen=True)
class Part:
    """One environment-setting part of the report: its claims, from which runs, beside which paper table."""

    env: str
    setting: str
    claims: Callable[[SettingRuns | None], list[Claim]]
    reported: str | None  # the paper's table in paper/reported/, if it prints one


PARTS = (
    Part("hopper", "prolonged", claims_hopper_prolonged, "table6_hopper_prolonged.csv"),
    Part("walker2d", "prolonged", claims_walker_prolonged, "table7_walker_prolonged.csv"),
    Part("metaworld", "prolonged", claims_metaworld_prolonged, None),
    Part("hopper", "frequent", claims_hopper_frequent, "table9_hopper_frequent.csv"),
    Part("hopper", "sine", claims_hopper_sine, None),
)


def evaluate_parts(profile: str, seeds: list[int], results: str | Path | None = None,
                   shipped: str | Path | None = None) -> list[tuple[Part, SettingRuns | None, list[Claim]]]:
    """Each part's runs (``None`` where none exist) and claims at ``profile``, seed-gated."""
    out = []
    for part in PARTS:
        runs = load_setting(part.setting, profile, seeds, results, shipped, env=part.env)
        claims = part.claims(runs)
        for c in claims:
            gate_on_seeds(c)
        out.append((part, runs, claims))
    return out


def part_sections(profile: str, parts: Sequence[tuple[Part, SettingRuns | None, list[Claim]]]) -> list[str]:
    """Markdown: per environment-setting part, the claims with their verdicts and evidence, and the phase
    table beside the paper's where it prints one. Meta-World parts state the task versions."""
    out = []
    for part, runs, claims in parts:
        out += [f"## {env_label(part.env)} {part.setting} (`{profile}` profile)", ""]
        if part.env == "metaworld":
            out += ["Tasks: reach-v3, button-press-topdown-v3, push-v3 (the paper ran the -v2 tasks; SPEC §4.3). "
                    "Meta-World ignores `reset(seed=...)`: each task's training env and each evaluation env (built "
                    "once per run, seeded through `gymnasium.make`) draws its episodes' goal and object variations "
                    "from its own generator, and the checkpoint holds every one of them, so a resumed run is "
                    "bit-identical to an uninterrupted one (paper/DEVIATIONS.md).", ""]
        for c in claims:
            out += [f"### ({c.key}) {c.text} **{c.verdict}**", "", *(c.evidence or ["No runs yet."]), ""]
        if runs is not None and part.reported is not None:
            out += [f"Ours beside the paper's {part.reported.split('_')[0].replace('table', 'Table ')}:", "",
                    *phase_table_with_ci(runs, part.reported)]
    return out


def verdict_rows(parts: Sequence[tuple[Part, SettingRuns | None, list[Claim]]]) -> list[tuple[str, str]]:
    """(claim text with its key, verdict) for every claim of ``parts``, in order."""
    return [(f"({c.key}) {c.text}", c.verdict) for _, _, claims in parts for c in claims]

