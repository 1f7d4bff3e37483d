"""The benchmarks run and report (never timed here: their numbers mean nothing on a loaded CI machine).

``python -m benchmarks learner --json`` prints strict JSON with positive rates, and ``--record FILE``
(both benchmarks) appends one row per run to a CSV file with a fixed header, refusing a file of another
layout.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest
import torch

from benchmarks import buffers, learner, record

TINY_LEARNER = ["--steps", "4", "--rounds", "2", "--warmup", "512", "--update-reps", "2"]
TINY_BUFFERS = ["--capacity", "600", "--adds", "20", "--samples", "5", "--repeats", "1", "--buffers", "fifo,hrb"]


@pytest.fixture(autouse=True)
def _keep_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)  # the benchmarks set the process's thread count


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow  # seconds of real training; make test runs it, make check does not
def test_learner_bench_runs_and_prints_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert learner.main([*TINY_LEARNER, "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    for key in ("ours_steps_per_s", "sb3_steps_per_s", "ratio", "ours_curiosity_steps_per_s", "achieved_gflops",
                "matmul_peak_gflops"):
        assert isinstance(result[key], float) and result[key] > 0, key
    assert result["ratio"] == pytest.approx(result["ours_steps_per_s"] / result["sb3_steps_per_s"])
    assert set(result["step_ms_breakdown"]) == set(learner.PARTS) and result["step_ms_breakdown"]["buffer"] > 0
    assert learner.main(["--steps", "1", "--rounds", "2"]) == 2  # fewer steps than rounds is refused


@pytest.mark.slow  # seconds of real training; make test runs it, make check does not
def test_learner_record_appends_a_row(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "sub" / "results.csv"
    assert learner.main([*TINY_LEARNER, "--no-sb3", "--no-curiosity", "--record", str(out)]) == 0
    (row,) = _rows(out)
    assert row["bench"] == "learner" and row["command"].startswith("python -m benchmarks learner --steps 4")
    result = json.loads(row["result"])
    assert result["ours_steps_per_s"] > 0 and result["sb3_steps_per_s"] is None  # skipped engine: null
    assert "ours" in row["summary"] and row["commit"] and row["machine"]
    assert "ours SAC" in capsys.readouterr().out  # the table is still printed


def test_buffers_json_and_record(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "results.csv"
    for _ in range(2):
        assert buffers.main([*TINY_BUFFERS, "--json", "--record", str(out)]) == 0
        printed = json.loads(capsys.readouterr().out)
        assert [r["buffer"] for r in printed["buffers"]] == ["fifo", "hrb"]
    rows = _rows(out)
    assert len(rows) == 2 and all(r["bench"] == "buffers" for r in rows)
    assert [b["buffer"] for b in json.loads(rows[1]["result"])["buffers"]] == ["fifo", "hrb"]
    assert "fifo" in rows[0]["summary"] and "SB3" in rows[0]["summary"]


def test_record_refuses_a_file_of_another_layout(tmp_path: Path) -> None:
    other = tmp_path / "other.csv"
    other.write_text("a,b\n1,2\n")
    with pytest.raises(ValueError, match="record into a new file"):
        record.append(other, "buffers", [], "s", {})
    assert other.read_text() == "a,b\n1,2\n"  # untouched
