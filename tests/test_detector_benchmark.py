"""``python -m benchmarks detectors`` on shipped streams: the offline SNR rule reproduces the detections
the runs recorded, the scoring rules, and the scale-free separator's rows on a prolonged stream."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from benchmarks import detectors
from curiosity_paper import separators
from curiosity_replay.algos.shift_detector import DEFAULT_ARL, detect_log_shift
from curiosity_replay.experiments.results import ResultsStore
from curiosity_replay.experiments.runner import RunSpec
from curiosity_replay.paths import shipped_results_dir


def _shipped_run(setting: str, profile: str = "quick", seed: int = 0) -> Path:
    root = shipped_results_dir()
    if not root.is_dir():
        pytest.skip("no shipped results (paper/results/) beside this installation")
    rid = RunSpec("pendulum", setting, "hrbts", seed, profile).run_id()  # the default detector's run
    assert ResultsStore(root).is_complete(rid), f"expected the shipped HRBTS {setting} {profile} seed {seed} run"
    return root / rid


@pytest.fixture(scope="module")
def two_streams(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results folder holding copies of two shipped HRBTS runs: prolonged and the stationary control."""
    root = tmp_path_factory.mktemp("detector_streams")
    for setting in ("prolonged", "prolonged_stationary"):
        run = _shipped_run(setting)
        shutil.copytree(run, root / run.name)
    return root


def test_snr_replay_reproduces_the_recorded_detections(two_streams: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert detectors.main(["--results", str(two_streams), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["streams"] == 2 and result["reproduced"] == 2
    rows = {(r["setting"], r["detector"]): r for r in result["rows"]}
    assert set(rows) == {(s, d) for s in ("prolonged", "prolonged_stationary") for d in separators.DETECTORS}
    streams = {s["setting"]: s for s in separators.load_streams(two_streams)}
    for setting, stream in streams.items():
        snr = rows[(setting, "snr")]
        assert snr["reproduces_recorded"] is True
        assert snr["detection_steps"] == [int(stream["steps"][i]) for i in stream["recorded"]]
    prolonged = rows[("prolonged", "snr")]
    assert prolonged["change_points"] == 2 and prolonged["recall"] == 1 and prolonged["precision"] == 1
    assert rows[("prolonged_stationary", "snr")]["detections"] == 0


def test_the_scale_free_separator_on_the_shipped_prolonged_stream(two_streams: Path) -> None:
    result = separators.run_detectors(separators.load_streams(two_streams), DEFAULT_ARL)
    rows = {(r["setting"], r["detector"]): r for r in result["rows"]}
    new, snr = rows[("prolonged", "logshift")], rows[("prolonged", "snr")]
    assert new["recall"] == 1 and new["precision"] == 1
    assert new["worst_latency"] <= snr["worst_latency"]
    assert rows[("prolonged_stationary", "logshift")]["detections"] == 0


def test_the_table_names_the_reproduction_and_the_goals(two_streams: Path,
                                                        capsys: pytest.CaptureFixture[str]) -> None:
    assert detectors.main(["--results", str(two_streams)]) == 0
    out = capsys.readouterr().out
    assert "reproduces the recorded detections exactly on 2 of 2 streams" in out
    assert "| pendulum | prolonged | quick | 0 | snr | logshift |" in out
    assert "no detection on the stationary controls" in out


def test_an_empty_results_folder_is_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert detectors.main(["--results", str(tmp_path)]) == 1
    assert "no HRBTS run with a detector trace" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        detectors.main(["--arl", "10"])  # below 6·BLOCK: refused by the parser


def test_scoring_rules() -> None:
    cps = [1_000, 5_000]
    s = separators.score([500, 1_100, 1_200, 7_500, 5_050], cps, 10_000, max_latency=2_000)
    # 500: before any change; 1_100: true (latency 100); 1_200: a second one, false; 7_500: later than
    # 5_000 + 2_000, false; 5_050: true (latency 50).
    assert (s["detections"], s["true"], s["false"], s["found"]) == (5, 2, 3, 2)
    assert s["latencies"] == [100, 50] and s["worst_latency"] == 100 and s["mean_latency"] == 75
    assert s["precision"] == pytest.approx(0.4) and s["recall"] == 1 and s["false_per_100k"] == 30
    # A detection after the next change point belongs to that one, not to the earlier.
    assert separators.score([5_500], [1_000, 5_000], 10_000)["latencies"] == [500]
    none = separators.score([], [], 1_000)
    assert none["precision"] is None and none["recall"] is None and none["mean_latency"] is None


def test_a_stream_is_checked_against_the_detector_its_run_used() -> None:
    """A live logshift run records logshift's detections (at its own arl): its reproduction is judged on
    that replay, never on the SNR rule's, and its rows name the run's detector and other overrides."""
    rng = np.random.default_rng(0)
    values = np.exp(np.concatenate([rng.normal(0, 0.2, 6_000), rng.normal(2.0, 0.2, 6_000)]))
    run_arl = 1e6
    recorded = np.asarray(detect_log_shift(values, run_arl), dtype=np.int64)
    assert len(recorded) >= 1
    stream = {"run_id": "x", "env": "pendulum", "setting": "prolonged", "profile": "quick", "seed": 0,
              "values": values, "steps": np.arange(len(values), dtype=np.int64), "recorded": recorded,
              "change_points": [6_000], "detector": {"n": 100, "k": 50, "m": 3.0}, "kind": "logshift",
              "arl": run_arl, "overrides": {"detector.kind": "logshift", "task_similarity": True}}
    result = separators.run_detectors([stream], DEFAULT_ARL)
    rows = {r["detector"]: r for r in result["rows"]}
    assert result["reproduced"] == 1 and rows["logshift"]["reproduces_recorded"] is True
    assert "reproduces_recorded" not in rows["snr"]
    assert rows["snr"]["run_detector"] == "logshift task_similarity=True"
    stream["recorded"] = recorded + 1  # a trace that is not the run's detector's: refused
    assert separators.run_detectors([stream], DEFAULT_ARL)["reproduced"] == 0
