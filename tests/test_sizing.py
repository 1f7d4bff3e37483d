"""The profile sizing check (`python -m curiosity_paper sizing`): its bar, its window, the scales a run answers."""

from __future__ import annotations

import pandas as pd
import pytest

from curiosity_paper import sizing
from curiosity_replay import paths
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore

#: The shipped Pendulum prolonged FIFO seed-0 runs: quick (0.3) and paper profile.
QUICK_FIFO0, PAPER_FIFO0 = "44364784b0cbe8fa", "5484796ae432ae24"


def test_the_bar_is_half_the_papers_phase_1_fifo_mean():
    assert sizing.target("hopper").threshold == pytest.approx(1268.2 / 2)
    assert sizing.target("walker2d").threshold == pytest.approx(1641.0 / 2)
    assert sizing.target("pendulum").threshold == pytest.approx(-230.7 * 2)  # negative returns: twice as far
    assert (sizing.target("metaworld").value, sizing.target("metaworld").threshold) == ("success", 0.5)


def test_the_score_is_the_mean_over_the_last_fifth_of_the_window():
    curve = pd.DataFrame({"step": [0, 5000, 10000, 15000, 20000, 25000], "return": [0, 1, 2, 3, 10, 20]})
    assert sizing.window_score(curve, 25000, "return") == 15.0  # the evaluations at 20 000 and 25 000
    assert sizing.window_score(curve.rename(columns={"return": "success"}), 25000, "success") == 20.0
    with pytest.raises(ValueError, match="evaluate more often"):
        sizing.window_score(curve, 3000, "return")


def config(env, setting, profile, overrides=None):
    return load_config(env, setting, profile, overrides).to_dict()


def test_a_sizing_run_answers_every_scale_it_agrees_with_step_for_step():
    hopper = config("hopper", "prolonged_first", "quick", {"time_scale": 1.0, "buffer_scale": 1.0})
    assert sizing.readable_scales("hopper", hopper) == list(sizing.SCALES)  # N = the window: no eviction
    # Walker2d's halved window (125 000) is longer than its halved N (50 000): FIFO evicts, so only its own scale.
    halved = config("walker2d", "prolonged_first", "quick", {"time_scale": 0.5, "buffer_scale": 0.5})
    assert sizing.readable_scales("walker2d", halved) == [0.5]
    # The quick profile runs Walker2d at the paper's length, the smallest scale its sizing run passes.
    assert sizing.readable_scales("walker2d", config("walker2d", "prolonged_first", "quick")) == [1.0]
    # A grid's run evaluates with its own profile's settings: it answers its own scale only.
    assert sizing.readable_scales("hopper", config("hopper", "prolonged", "quick")) == [0.5]


def test_the_shipped_pendulum_fifo_runs_give_the_issue_numbers():
    """At the paper profile FIFO seed 0 reaches -252 on l = 1.0 (the paper's -231): it passes; at the quick
    profile's 0.3 it does not learn l = 1.0 before the change (the lesson that asks for this check)."""
    store = ResultsStore(paths.shipped_results_dir())
    [paper] = sizing.scale_rows(store.load(PAPER_FIFO0)).itertuples()
    assert (paper.scale, paper.window, round(paper.score, 1), paper.passes) == (1.0, 20000, -252.4, True)
    [quick] = sizing.scale_rows(store.load(QUICK_FIFO0)).itertuples()
    assert (quick.scale, quick.window, quick.passes) == (0.3, 6000, False)
    assert {r.run_id for r in sizing.sizing_runs(store)} >= {QUICK_FIFO0, PAPER_FIFO0}


def test_a_corrupt_run_or_a_missing_folder_is_one_error_line(tmp_path, capsys):
    rid = "67b4466e48c58567"
    (tmp_path / rid).mkdir()
    (tmp_path / rid / "run.json").write_text("{bad")
    for folder, says in ((tmp_path, f"{tmp_path / rid / 'run.json'} is not valid JSON"),
                         (tmp_path / "nowhere", "does not exist")):
        with pytest.raises(SystemExit) as exc:
            sizing.main(["--results", str(folder)])
        assert exc.value.code == 2
        captured = capsys.readouterr()
        assert captured.err.startswith("error: ") and says in captured.err and captured.err.count("\n") == 1
        assert captured.out == "", "nothing is printed before the error"
    assert (tmp_path / rid / "run.json").read_text() == "{bad"
