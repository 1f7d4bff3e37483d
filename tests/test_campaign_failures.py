"""A campaign run that fails, or one that cannot start, is reported the moment it happens, not when the other
runs in flight end hours later; then no run starts, the runs in flight train to their end, and the campaign
exits with an error (curiosity_paper.campaign_pool). Real smoke runs on two workers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from curiosity_paper import campaign, parking
from curiosity_replay.experiments.results import ResultsStore
from sweep_process import SWEEP_ENV

ROOT = Path(__file__).resolve().parents[1]

#: Seed 0 trains for seconds; seeds 1 and 2 are the ones a test makes fail or waits for.
RUNS = """
[[entry]]
env = "pendulum"
setting = "prolonged"
profile = "smoke"
buffers = ["fifo"]
seeds = "0-2"
{extra}why = "runs of seconds"
"""
#: Narrow networks at half the smoke length: a run of about two seconds.
TINY = 'set = { "sac.hidden" = [32, 32], time_scale = 0.004 }\n'


def _campaign(tmp_path: Path, extra: str = "") -> tuple[Path, Path, Path, list[campaign.PlannedRun]]:
    """(campaign file, results folder, parked folder, its three planned runs)."""
    path = tmp_path / "campaign.toml"
    path.write_text(RUNS.format(extra=extra))
    results, parked = (tmp_path / "results").resolve(), tmp_path / "parked"
    return path, results, parked, campaign.plan(campaign.load_campaign(path), results, tmp_path / "shipped", parked)


def _line(lines: list[str], text: str) -> int:
    """The index of the first of ``lines`` that holds ``text``."""
    return next(i for i, line in enumerate(lines) if text in line)


@pytest.mark.slow
def test_a_failed_run_is_reported_at_once_while_the_other_trains_to_its_end(tmp_path):
    path, results, parked, (first, second, third) = _campaign(tmp_path)
    results.mkdir()
    (results / second.run_id).write_text("")  # a file where its run folder goes: the run fails as it starts
    out = subprocess.run([sys.executable, "-m", "curiosity_paper", "campaign", "--file", str(path), "--results",
                          str(results), "--parked", str(parked), "--workers", "2"],
                         cwd=ROOT, env=SWEEP_ENV, capture_output=True, text=True, timeout=600)
    lines = out.stdout.splitlines()
    failed = f"run {second.job.spec().label()} ({second.run_id}) failed: FileExistsError"
    assert _line(lines, failed) < _line(lines, f"{first.job.spec().label()} done in"), out.stdout
    assert "no further run starts; the 1 run(s) in flight go on to their end" in out.stdout
    assert out.returncode == 1 and f"error: {failed}" in out.stderr and "Traceback" not in out.stderr
    assert ResultsStore(results).is_complete(first.run_id)
    assert third.run_id not in out.stdout and not (results / third.run_id).exists()  # nothing started after it


@pytest.mark.slow
def test_a_run_that_cannot_start_is_reported_at_once_and_nothing_starts_after_it(tmp_path, capsys):
    path, results, parked, (first, second, third) = _campaign(tmp_path, TINY)
    elsewhere = ResultsStore(tmp_path / "elsewhere")
    elsewhere.checkpoint_file(second.run_id).parent.mkdir(parents=True)
    elsewhere.checkpoint_file(second.run_id).write_bytes(parking.ckpt.dumps({"run_id": second.run_id, "t": 200}))
    parking.park(second.run_id, elsewhere, parked)
    (parked / f"{second.run_id}.pt").write_bytes(b"not the bytes its sidecar names")
    with pytest.raises(campaign.CampaignError, match="does not match the size and sha256") as err:
        campaign.train(campaign.load_campaign(path), results, workers=2, shipped=tmp_path / "shipped",
                       parked=parked)
    lines = capsys.readouterr().out.splitlines()
    failed = f"starting {second.job.spec().label()} ({second.run_id}) failed: ValueError"
    assert _line(lines, failed) < _line(lines, f"{first.job.spec().label()} done in")
    assert [s["run_id"] for s in err.value.done] == [first.run_id] and str(err.value).startswith(failed)
    assert not ResultsStore(results).checkpoint_file(second.run_id).exists()
    assert not any(third.run_id in line for line in lines)
