"""The claims about Hopper, Walker2d and Meta-World (:mod:`curiosity_paper.env_claims`): their rules and their parts."""

from __future__ import annotations

from curiosity_paper import env_claims
from curiosity_paper.verdicts import FAILS, HOLDS, NOT_RUN, UNCLEAR


def test_the_group_rule_can_come_out_every_way():
    group = ("fifo", "mtr")
    clear = {"fifo": (10.0, 9.0, 11.0), "mtr": (5.0, 4.0, 6.0), "hrb": (2.0, 1.0, 3.0), "hcb": (3.0, 2.0, 4.0)}
    assert env_claims.group_verdict(clear, group) == HOLDS
    beaten = {**clear, "hcb": (20.0, 19.0, 21.0)}
    assert env_claims.group_verdict(beaten, group) == FAILS
    overlap = {**clear, "hcb": (9.5, 8.0, 12.0)}
    assert env_claims.group_verdict(overlap, group) == UNCLEAR
    assert env_claims.group_verdict({"fifo": (1.0, 0.0, 2.0)}, group) == NOT_RUN


def test_a_claim_of_halves_needs_every_half():
    assert env_claims.both(HOLDS, HOLDS) == HOLDS
    assert env_claims.both(HOLDS, UNCLEAR) == UNCLEAR
    assert env_claims.both(UNCLEAR, FAILS, HOLDS) == FAILS


def test_every_part_without_runs_is_not_evaluated(tmp_path):
    parts = env_claims.evaluate_parts("quick", [0, 1, 2], results=tmp_path / "none", shipped=tmp_path / "none")
    rows = env_claims.verdict_rows(parts)
    keys = [text.split(")")[0].lstrip("(") for text, _ in rows]
    assert keys == ["h1", "h2", "h3", "w1", "w2", "m1", "m2", "hf1", "hf2", "hs1"]
    assert {verdict for _, verdict in rows} == {NOT_RUN}
    text = "\n".join(env_claims.part_sections("quick", parts))
    assert "## Meta-World prolonged" in text and "reach-v3" in text and "reset(seed=...)" in text
