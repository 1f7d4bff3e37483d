"""Shipping a finished run (:func:`curiosity_paper.shipping.ship`): the source is removed only once a complete,
checked copy stands in ``paper/results/``."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from curiosity_paper import shipping
from curiosity_replay.experiments.results import CorruptResultsError, ResultsStore

SHIPPED = Path(__file__).resolve().parents[1] / "paper" / "results"
RID = "a278563394bd7dc4"  # Hopper prolonged FIFO seed 0 (quick), a shipped run


@pytest.fixture
def source(tmp_path: Path) -> Path:
    """A results folder holding a copy of one shipped run (a finished run as a campaign leaves it)."""
    results = tmp_path / "results"
    shutil.copytree(SHIPPED / RID, results / RID)
    return results


def test_a_target_holding_part_of_the_run_does_not_count_as_shipped(source, tmp_path):
    """A target with the run's ``run.json`` alone (an interrupted hand copy) is not "the same files": the
    source, the only complete copy, stays."""
    shipped = tmp_path / "shipped"
    (shipped / RID).mkdir(parents=True)
    shutil.copy(source / RID / "run.json", shipped / RID / "run.json")
    with pytest.raises(FileExistsError, match="other contents"):
        shipping.ship([RID], source, shipped, tmp_path / "parked")
    ResultsStore(source).load(RID).verify()


def test_a_copy_damaged_on_the_way_is_caught_before_the_source_goes(source, tmp_path, monkeypatch):
    real_copytree = shutil.copytree

    def truncating_copytree(src, dst, **kwargs):
        out = real_copytree(src, dst, **kwargs)
        damaged = Path(dst) / "eval.parquet"
        damaged.write_bytes(damaged.read_bytes()[:100])
        return out

    monkeypatch.setattr(shipping.shutil, "copytree", truncating_copytree)
    shipped = tmp_path / "shipped"
    shipped.mkdir()
    with pytest.raises(CorruptResultsError, match="differs from it; nothing was shipped"):
        shipping.ship([RID], source, shipped, tmp_path / "parked")
    ResultsStore(source).load(RID).verify()  # the source is whole
    assert list(shipped.iterdir()) == []     # and no copy, staged or not, is left


def test_a_run_already_shipped_with_the_same_files_leaves_the_source(source, tmp_path):
    shipped = tmp_path / "shipped"
    shutil.copytree(source / RID, shipped / RID)
    (source / RID / "live.csv").write_text("step\n0\n")  # the live log is not shipped: not a difference
    [line] = shipping.ship([RID], source, shipped, tmp_path / "parked")
    assert line.startswith(f"{RID}: already shipped with the same files")
    assert not (source / RID).exists()
    ResultsStore(shipped).load(RID).verify()


def test_a_run_from_uncommitted_code_is_refused_and_left_byte_for_byte(source, tmp_path):
    sidecar = source / RID / "run.json"
    meta = json.loads(sidecar.read_text())
    meta["provenance"]["git_commit"] = "0" * 40 + "+dirty"
    sidecar.write_text(json.dumps(meta))
    before = {p.name: p.read_bytes() for p in (source / RID).iterdir()}
    with pytest.raises(ValueError, match="not a commit"):
        shipping.ship([RID], source, tmp_path / "shipped", tmp_path / "parked")
    assert {p.name: p.read_bytes() for p in (source / RID).iterdir()} == before
