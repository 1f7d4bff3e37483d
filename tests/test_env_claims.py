"""The claims about Hopper, Walker2d and Meta-World (:mod:`curiosity_paper.env_claims`): their rules and their parts."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import pandas as pd
import pytest

from curiosity_paper import env_claims, verdicts
from curiosity_paper.verdicts import FAILS, HOLDS, NOT_RUN, UNCLEAR, SettingRuns, gate_on_seeds, load_setting
from curiosity_replay.experiments.config import load_config


def test_the_group_rule_can_come_out_every_way():
    group = ("fifo", "mtr")
    clear = {"fifo": (10.0, 9.0, 11.0), "mtr": (5.0, 4.0, 6.0), "hrb": (2.0, 1.0, 3.0), "hcb": (3.0, 2.0, 4.0)}
    assert verdicts.group_verdict(clear, group) == HOLDS
    beaten = {**clear, "hcb": (20.0, 19.0, 21.0)}
    assert verdicts.group_verdict(beaten, group) == FAILS
    overlap = {**clear, "hcb": (9.5, 8.0, 12.0)}
    assert verdicts.group_verdict(overlap, group) == UNCLEAR
    assert verdicts.group_verdict({"fifo": (1.0, 0.0, 2.0)}, group) == NOT_RUN


def test_the_order_rules_can_come_out_every_way():
    """``ahead`` (every buffer of one group above every buffer of another) and HCB second (h6, m4)."""
    order = {"hrbts": (0.9, 0.88, 0.92), "hcb": (0.8, 0.78, 0.82), "hrb": (0.6, 0.58, 0.62),
             "mtr": (0.5, 0.48, 0.52), "fifo": (0.0, 0.0, 0.0)}
    assert verdicts.ahead(order, ("hrbts", "hcb"), ("hrb", "mtr", "fifo")) == HOLDS
    assert verdicts.hcb_second(order) == HOLDS
    hcb_first = {**order, "hcb": (0.95, 0.94, 0.96)}  # Hopper seed 0's order: HCB above HRBTS
    assert verdicts.hcb_second(hcb_first) == FAILS
    assert verdicts.ahead(hcb_first, ("hrbts", "hcb"), ("hrb", "mtr", "fifo")) == HOLDS
    hrb_above_hcb = {**order, "hrb": (0.85, 0.84, 0.86)}
    assert verdicts.ahead(hrb_above_hcb, ("hrbts", "hcb"), ("hrb", "mtr", "fifo")) == FAILS
    overlap = {**order, "hrb": (0.79, 0.70, 0.81)}
    assert verdicts.hcb_second(overlap) == UNCLEAR
    # MTR clear above HCB refutes it, whatever a wide HRB interval (with the highest mean) does.
    wide = {**order, "mtr": (0.86, 0.85, 0.87), "hrb": (0.9, 0.5, 1.3)}
    assert verdicts.hcb_second(wide) == FAILS
    assert verdicts.ahead({"hrbts": (1.0, 1.0, 1.0)}, ("hrbts",), ("hcb",)) == NOT_RUN  # HCB has no value


def test_not_first_swaps_the_first_rule():
    hcb_top = {"hcb": (0.9, 0.88, 0.92), "hrbts": (0.7, 0.68, 0.72)}
    assert verdicts.first("hcb")(hcb_top) == HOLDS and verdicts.not_first("hcb")(hcb_top) == FAILS
    hrbts_top = {"hcb": (0.7, 0.68, 0.72), "hrbts": (0.9, 0.88, 0.92)}
    assert verdicts.not_first("hcb")(hrbts_top) == HOLDS
    overlap = {"hcb": (0.8, 0.7, 0.9), "hrbts": (0.79, 0.7, 0.9)}
    assert verdicts.not_first("hcb")(overlap) == UNCLEAR
    assert verdicts.not_first("hcb")({"hcb": (0.8, 0.7, 0.9)}) == NOT_RUN
    assert verdicts.first("fifo", higher=False)({"fifo": (1.0, 0.5, 1.5), "hrb": (3.0, 2.5, 3.5)}) == HOLDS


def test_the_late_phase_reading_uses_the_claims_own_rule():
    """(h3) on shipped Hopper seed 0: MTR's late-phase return on p = 8.75 (1 563) tops every buffer, so the
    group rule "FIFO or MTR first" reads holds there too, whatever HRBTS (879) does."""
    runs = load_setting("prolonged", "quick", [0], None, None, env="hopper")
    (claim,) = [c for c in env_claims.claims_hopper_prolonged(runs) if c.key == "h3"]
    text = "\n".join(claim.evidence)
    assert "| MTR | 1514.7 [1514.7, 1514.7] | seed 0: 1514.7 | 1563.0 [1563.0, 1563.0] | 1 |" in text
    assert "On the late-phase statistic the same rule would read: holds." in text


def test_a_claim_of_halves_needs_every_half():
    assert verdicts.both(HOLDS, HOLDS) == HOLDS
    assert verdicts.both(HOLDS, UNCLEAR) == UNCLEAR
    assert verdicts.both(UNCLEAR, FAILS, HOLDS) == FAILS


def test_every_part_without_runs_is_not_evaluated(tmp_path):
    parts = env_claims.evaluate_parts("quick", [0, 1, 2], results=tmp_path / "none", shipped=tmp_path / "none")
    rows = env_claims.verdict_rows(parts)
    keys = [text.split(")")[0].lstrip("(") for text, _ in rows]
    assert keys == ["h1", "h2", "h3", "h4", "h5", "h6", "w1", "w2", "w3", "w4", "m1", "m2", "m3", "m4",
                    "hf1", "hf2", "hf3", "hs1", "hs2"]
    assert {verdict for _, verdict in rows} == {NOT_RUN}
    text = "\n".join(env_claims.part_sections("quick", parts))
    assert "## Meta-World prolonged" in text and "reach-v3" in text and "reset(seed=...)" in text


def _hopper_detections(per_seed: dict[int, list[int]]) -> SettingRuns:
    """Hopper prolonged (quick: change points 25 000 and 175 000, W = 5 000) with HRBTS detecting at
    ``per_seed``'s steps; only the index, the boundaries and the config are read."""
    index = pd.DataFrame([{"buffer": "hrbts", "seed": s, "run_id": f"hrbts{s}"} for s in per_seed])
    bounds = pd.DataFrame([{"buffer": "hrbts", "seed": s, "run_id": f"hrbts{s}", "step": step}
                           for s, steps in per_seed.items() for step in steps])
    no_trace = pd.DataFrame(columns=["seed", "index", "value", "boundary", "quiet_count", "std", "env_time"])
    ctx = SimpleNamespace(config=load_config("hopper", "prolonged", "quick"), table=lambda name, buffers: no_trace)
    return SettingRuns(ctx, index, pd.DataFrame(), pd.DataFrame(), bounds)  # type: ignore[arg-type]


@pytest.mark.parametrize(("per_seed", "verdict"), [
    ({0: [25_400, 175_900], 1: [26_000, 178_000]}, HOLDS),        # both change points on every seed
    ({0: [23_583, 105_628], 1: [23_583, 105_628]}, FAILS),         # shipped seed 0's: early, then mid-phase
    ({0: [25_400, 175_900], 1: [25_400]}, UNCLEAR),                # mean recall 0.75: neither
    ({0: [25_400, 60_000, 90_000, 175_900], 1: [25_400, 175_900]}, HOLDS),  # precision 0.5 on seed 0 is enough
])
def test_the_hopper_detection_claim_can_come_out_every_way(per_seed, verdict):
    (claim,) = [c for c in env_claims.claims_hopper_prolonged(_hopper_detections(per_seed)) if c.key == "h4"]
    gate_on_seeds(claim)
    assert claim.verdict == verdict
    text = "\n".join(claim.evidence)
    assert "| 0 | " + ", ".join(map(str, per_seed[0])) + " |" in text
    assert "cannot check them: no detector trace of seed 0, 1" in text  # no trace here: no replay is claimed


def test_the_hopper_detection_claim_needs_two_hrbts_seeds():
    (claim,) = [c for c in env_claims.claims_hopper_prolonged(_hopper_detections({0: [23_583, 105_628]}))
                if c.key == "h4"]
    gate_on_seeds(claim)
    assert claim.verdict == UNCLEAR and "would read: does not hold" in claim.evidence[-1]


def test_the_shipped_hopper_detections_are_what_the_offline_rule_gives():
    """Seed 0 of Hopper prolonged (shipped): the live detections, replayed on the recorded curiosity stream by
    the offline detector, with the task at each and the quiet count it fired on."""
    runs = load_setting("prolonged", "quick", [0], None, None, env="hopper")
    (claim,) = [c for c in env_claims.claims_hopper_prolonged(runs) if c.key == "h4"]
    text = "\n".join(claim.evidence)
    assert "| 0 | 23583, 105628 | 0.00 | 0.00 |" in text
    assert "finds exactly the recorded boundaries" in text
    assert "| 0 | 23583 | 0.75 | 20788 | 0.403 | 23583, 105628 | 105628 |" in text  # the paper's k: no early one


@pytest.mark.parametrize(("per_seed", "verdict"), [
    ({0: [], 1: []}, HOLDS),          # no detection on two seeds
    ({0: [], 1: [90_000]}, FAILS),     # a count: one detection on one seed refutes it
    ({0: [90_000]}, FAILS),
    ({0: []}, UNCLEAR),                # one quiet seed is not yet evidence
])
def test_the_no_detection_claims_count_detections(per_seed, verdict):
    (hf2,) = [c for c in env_claims.claims_hopper_frequent(_hopper_detections(per_seed)) if c.key == "hf2"]
    (hs2,) = [c for c in env_claims.claims_hopper_sine(_hopper_detections(per_seed)) if c.key == "hs2"]
    for claim in (hf2, hs2):
        gate_on_seeds(claim)
        assert claim.verdict == verdict


def test_a_detector_that_never_fired_says_how_close_it_came():
    """Walker2d prolonged seed 0 (shipped): HRBTS detects nothing; its trace shows why, the window's σ peaking at
    3.409, 1 541 offers into p = 7.4, against the threshold 1/m = 5 (m = 0.2, paper Table 2)."""
    runs = load_setting("prolonged", "quick", [0], None, None, env="walker2d")
    (claim,) = [c for c in env_claims.claims_walker_prolonged(runs) if c.key == "w3"]
    text = "\n".join(claim.evidence)
    assert "| 0 | none | nan | 0.00 |" in text and "σ > 1/m = 5.000" in text
    assert "| 0 | none (largest σ: 251541) | 7.40 | 249541 | 3.409 | none | none |" in text
    assert "the paper's k, which this profile keeps" in text


def test_an_hrbts_run_without_a_boundary_is_checked_against_hrb():
    """HRBTS that detects nothing is HRB (SPEC §3.8): Walker2d seed 0's evaluations are HRB's value for value;
    one return changed makes the check say so."""
    runs = load_setting("prolonged", "quick", [0], None, None, env="walker2d")
    assert "equal HRB's value for value" in env_claims.acts_as_hrb(runs)[-1]
    evals = runs.evals.copy()
    evals.loc[evals.index[evals["buffer"] == "hrbts"][5], "return"] += 1e-3
    assert "differ from HRB's" in env_claims.acts_as_hrb(replace(runs, evals=evals))[-1]
    hopper = load_setting("prolonged", "quick", [0], None, None, env="hopper")
    assert env_claims.acts_as_hrb(hopper) == []  # HRBTS detected there: no such check
