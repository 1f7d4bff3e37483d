"""The open problems' live claims (curiosity_paper.open_problems) on the shipped HRBTS runs, where the answer
is known: an arm compared with itself changes nothing, the SNR rule is exact on Pendulum prolonged, and the
paper's HRBTS opens a sub-reservoir per burst on Pendulum frequent."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from curiosity_paper import open_problems as op
from curiosity_paper.verdicts import FAILS, HOLDS, NOT_RUN, UNCLEAR
from curiosity_replay.paths import shipped_results_dir

SEEDS = [0, 1, 2]


@pytest.fixture(scope="module")
def stores():
    root = shipped_results_dir()
    if not root.is_dir():
        pytest.skip("no shipped results (paper/results/) beside this installation")
    return [root]


@pytest.fixture(scope="module")
def paper_arms(stores):
    arms = {s: op.load_arm(s, "quick", SEEDS, stores) for s in ("prolonged", "frequent", "sine")}
    for setting, arm in arms.items():
        assert arm.seeds == SEEDS, f"the shipped quick HRBTS {setting} runs are seeds 0-2"
    return arms


def test_the_snr_rule_is_exact_on_prolonged_so_x1_holds_for_it(paper_arms) -> None:
    arm = paper_arms["prolonged"]
    scores = op.detections(arm)
    assert all(s["recall"] == 1 and s["precision"] == 1 for s in scores.values())
    assert op.claim_x1(arm, arm).verdict == HOLDS


def test_an_arm_against_itself(paper_arms) -> None:
    sine, pro, freq = paper_arms["sine"], paper_arms["prolonged"], paper_arms["frequent"]
    assert op.claim_x2(sine, sine).verdict == FAILS  # not fewer detections than itself
    assert op.claim_x3(pro, pro).verdict == HOLDS  # every paired difference is 0
    y1 = op.claim_y1(freq, freq)
    assert y1.verdict == FAILS  # a zero difference is not above 0 (the interval is degenerate at 0)
    assert "oracle" in " ".join(y1.evidence)
    phases = op.phase_means(freq)
    assert len(phases) == len(freq.cfg.schedule.phases) and all(set(p) == set(SEEDS) for p in phases)
    assert any(line.startswith("| 1 | [") for line in y1.evidence)  # the first phase of the l = 1.0 table


def test_the_papers_hrbts_opens_a_sub_reservoir_per_burst_on_frequent(paper_arms) -> None:
    arm = paper_arms["frequent"]
    assert min(arm.subreservoirs.values()) > 3
    assert op.claim_y2(arm).verdict == FAILS


def test_the_papers_hrbts_opens_a_sub_reservoir_at_every_boundary(paper_arms) -> None:
    """HRBTS never merges, so (y3)'s first half holds for it on every setting, and its evenness equals its own."""
    for setting in ("prolonged", "frequent"):
        arm = paper_arms[setting]
        assert all(arm.subreservoirs[s] == arm.boundaries[s] + 1 for s in arm.seeds)
    assert op.claim_y3(paper_arms["prolonged"], paper_arms["prolonged"]).verdict == HOLDS


def test_each_boundary_is_told_where_its_data_went(paper_arms) -> None:
    """Pendulum frequent at quick: l = 1.4, then bursts of 1.0 at 9 683 and 24 508 and of 1.8 at 16 981."""
    arm = op.Arm("hrbts (task similarity)", paper_arms["frequent"].cfg, seeds=[7])
    arm.bounds = pd.DataFrame({"seed": 7, "step": [5000, 9800, 17100, 24600, 25000, 25500],
                               "subreservoir": [0, 1, 2, 1, 3, 0], "n_subreservoirs": [1, 2, 3, 3, 4, 4]})
    table = op.assignments(arm)
    assert table["task"].tolist() == [1.4, 1.0, 1.8, 1.0, 1.0, 1.0]
    assert table["decision"].tolist() == ["false alarm", "new task", "new task", "returned", "new, task held",
                                          "merged"]
    assert "false alarm 1, returned 1, new task 2, new, task held 1, merged 1" in op.assignment_lines(arm)[0]
    # The paper's HRBTS logs no target: every boundary opens the next sub-reservoir.
    plain = op.assignments(paper_arms["frequent"])
    assert set(plain["decision"]) <= {"new task", "new, task held"} and (plain["decision"] == "new, task held").any()
    # The returns to l = 1.4 go undetected, so a burst's sub-reservoir fills with l = 1.4 after the burst.
    shares = op.owner_shares(paper_arms["frequent"])
    assert sorted(shares) == SEEDS
    assert all(by_sub[0] > 0.95 and min(by_sub.values()) < 0.5 for by_sub in shares.values())


def test_missing_live_runs_are_not_evaluated(stores, paper_arms) -> None:
    claims = op.open_problem_claims("quick", SEEDS, [stores[0] / "no-such-folder"])
    assert [c.key for c in claims] == ["x1", "x2", "x3", "y1", "y2", "y3"]
    assert all(c.verdict == NOT_RUN for c in claims)
    empty = op.Arm("hrbts (log-shift)", paper_arms["prolonged"].cfg)
    assert op.claim_x1(empty, paper_arms["prolonged"]).verdict == NOT_RUN


def test_difference_rules() -> None:
    v = op.difference_verdict
    assert v(np.array([]), "zero", 0.1)[0] == NOT_RUN
    assert v(np.array([0.2]), "zero", 0.1)[0] == UNCLEAR  # one seed decides nothing
    assert v(np.array([0.01, 0.02]), "zero", None)[0] == UNCLEAR  # no noise margin: no verdict
    assert v(np.array([-0.1, 0.05, 0.1]), "zero", 0.2)[0] == HOLDS  # inside the noise
    assert v(np.array([-0.1, 0.05, 0.1]), "zero", 0.05)[0] == UNCLEAR  # straddles the margin
    assert v(np.array([0.2, 0.3, 0.25]), "zero", 0.1)[0] == FAILS  # beyond the noise on every resample
    assert v(np.array([0.2, 0.3, 0.25]), "positive", 0.1)[0] == HOLDS
    assert v(np.array([0.2, 0.3, 0.25]), "positive", 0.22)[0] == UNCLEAR  # better, but not beyond the noise
    assert v(np.array([-0.2, -0.3, 0.0]), "positive", 0.1)[0] == FAILS
    assert v(np.array([-0.2, 0.3, 0.25]), "positive", 0.1)[0] == UNCLEAR
    assert op.seed_noise({0: 1.0, 1: 3.0}) == pytest.approx(2 * np.std([1.0, 3.0], ddof=1))
    assert op.seed_noise({0: 1.0}) is None
    assert [op.count_verdict(failed, n) for failed, n in ((True, 1), (False, 1), (False, op.MIN_SEEDS))] \
        == [FAILS, UNCLEAR, HOLDS]  # one failing seed refutes; agreement needs MIN_SEEDS seeds


def test_the_offline_table_reads_every_recorded_stream_once(stores) -> None:
    lines = op.offline_table([stores[0], stores[0]])
    text = "\n".join(lines)
    assert "reproduces the recorded detections exactly on" in text
    rows = [line for line in lines if line.startswith("| pendulum | prolonged | quick | 0 | snr |")]
    assert len(rows) == 2  # the SNR-recorded stream: one row per detector, the duplicate store read once
