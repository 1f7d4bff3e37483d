"""``python -m benchmarks sb3_add`` runs and reports (never timed here: its numbers mean nothing on a loaded CI
machine); what it counts, the ensemble updates per add of each setting, is checked."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from benchmarks import sb3_add
from benchmarks.__main__ import BENCHES, main

TINY = ["--buffer-size", "300", "--adds", "8", "--rounds", "2", "--warm", "40", "--curiosity-start", "20",
        "--every", "4"]


@pytest.fixture(autouse=True)
def _keep_threads():
    threads = torch.get_num_threads()
    yield
    torch.set_num_threads(threads)  # the benchmark sets the process's thread count


def test_sb3_add_reports_every_setting_beside_sb3(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert BENCHES["sb3_add"] is sb3_add.main
    out = tmp_path / "results.csv"
    assert main(["sb3_add", *TINY, "--json", "--record", str(out)]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {r["setting"]: r for r in result["settings"]}
    assert list(rows) == ["fifo", "paper", "every4", "every4_burst"]
    assert result["sb3_add_us"] > 0 and (result["obs_dim"], result["act_dim"]) == (3, 1)
    for r in rows.values():
        assert r["add_us"] > 0 and r["ratio_vs_sb3"] == pytest.approx(r["add_us"] / result["sb3_add_us"])
        assert r["adds"] == 16 and len(r["ratio_vs_sb3_per_round"]) == 2
    # The timed adds follow 40 untimed ones, training from the 20th: ticks 21..36 of the cadence.
    assert rows["fifo"]["updates"] == 0
    assert rows["paper"]["updates"] == 16  # one per add
    assert rows["every4"]["updates"] == 4  # one per 4 adds
    assert rows["every4_burst"]["updates"] == 16  # four at every 4th add
    assert "every4" in out.read_text() and "sb3_add" in out.read_text()


def test_sb3_add_refuses_bad_arguments() -> None:
    with pytest.raises(SystemExit):
        sb3_add.main(["--paper", "cartpole,prolonged"])
    with pytest.raises(SystemExit):
        sb3_add.main(["--settings", "paper,every9"])
    with pytest.raises(SystemExit):
        sb3_add.main(["--adds", "0"])
