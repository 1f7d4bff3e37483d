"""`make reproduce` never trains by itself: it finds what is missing and prints commands and cost estimates."""

from __future__ import annotations

import inspect
import re
from pathlib import Path

import pandas as pd
import pytest

from curiosity_paper import context, manifest, planning, reproduce, reproduce_cli, training
from curiosity_paper.context import NoRunsError, open_artifact
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, run_id
from curiosity_replay.experiments.sweep import parse_buffers, parse_seeds

REPO = Path(__file__).resolve().parents[1]


def _fake_run(store: Path, env: str, setting: str, buffer: str, seed: int, profile: str = "smoke") -> str:
    rid = run_id(load_config(env, setting, profile).to_dict(), buffer, seed)
    ResultsStore(store).save(rid, {"env": env, "profile": profile, "wall_time_s": 10.0,
                                   "config": {"total_steps": 1200}}, {"eval": pd.DataFrame({"step": [0]})})
    return rid


def test_plan_lists_exactly_the_runs_no_store_holds(tmp_path):
    shipped, local = tmp_path / "shipped", tmp_path / "local"
    _fake_run(shipped, "pendulum", "prolonged", "fifo", 0)
    _fake_run(local, "pendulum", "prolonged", "hrb", 1)
    arts = manifest.load_manifest().select(["fig10", "fig12", "fig2"])
    grids = planning.plan_missing(arts, profile="smoke", seeds="0-1", results=local, shipped=shipped)
    [grid] = grids.values()
    assert grid.key == "pendulum/prolonged/smoke" and grid.total_runs == 10
    assert sorted(grid.runs) == sorted((b, s) for b in parse_buffers("all") for s in (0, 1)
                                       if (b, s) not in {("fifo", 0), ("hrb", 1)})
    assert grid.needed == {"fig10": (8, 10), "fig12": (8, 10), "fig2": (2, 2)}
    # The commands cover exactly the missing runs (a sweep over the whole grid would retrain shipped ones).
    cmds = grid.commands(local, workers=2)
    covered = set()
    for cmd in cmds:
        assert re.search(r"-m curiosity_replay sweep --env pendulum --setting prolonged --buffers \S+ --seeds \S+ "
                         r"--profile smoke --workers 2 --results ", cmd), cmd
        buffers = cmd.split("--buffers ")[1].split()[0].split(",")
        seeds = parse_seeds(cmd.split("--seeds ")[1].split()[0])
        covered |= {(b, s) for b in buffers for s in seeds}
    assert covered == set(grid.runs)


def test_describe_missing_gives_commands_and_costs(tmp_path):
    grid = planning.MissingGrid("hopper", "sine", "quick", 15, [("fifo", 0), ("fifo", 1), ("hrb", 0), ("hrb", 1)],
                                ["fig24"], {"fig24": (4, 15)})
    probe = planning.Probe(steps_per_s=50.0, steps=100, eval_s=2.0)
    cost = planning.estimate_cost("hopper", "sine", "quick", probe)
    cfg = load_config("hopper", "sine", "quick")
    assert cost.run_s == cfg.total_steps / 50.0 + (cfg.total_steps // cfg.eval_interval + 1) * 2.0
    text = planning.describe_missing({grid.key: grid}, {grid.key: cost}, results=tmp_path, workers=2)
    assert "--buffers fifo,hrb --seeds 0-1 --profile quick" in text
    assert "4 of 15 runs missing, needed by fig24" in text and "timed probe on this machine" in text
    assert "MISSING=train" in text
    assert context.batch_seconds(4, cost.run_s, 2) == 2 * cost.run_s


def test_default_skip_never_trains_and_skips_entries_without_runs_without_a_kernel(tmp_path):
    out = reproduce.reproduce(["fig11", "fig13"], profile="smoke", seeds="0", figures=tmp_path / "fig",
                              results=tmp_path / "res", shipped=tmp_path / "none", missing="skip", progress=False,
                              estimate=False)
    assert [r.status for r in out] == ["skipped", "skipped"] and all(r.seconds == 0.0 for r in out)
    assert not (tmp_path / "res").exists() or not any((tmp_path / "res").iterdir()), "nothing was trained"
    summary = reproduce.closing_summary(out, results_dir=tmp_path / "res", workers=2)
    assert "Skipped: fig11 (no run exists yet" in summary and "--env hopper --setting prolonged" in summary


def test_make_and_the_cli_default_to_skip(monkeypatch):
    assert re.search(r"^MISSING \?= skip$", (REPO / "Makefile").read_text(), flags=re.M)
    # A Python caller gets the same default as the command line, from the one constant.
    assert context.DEFAULT_MISSING == "skip"
    assert inspect.signature(reproduce.reproduce).parameters["missing"].default == context.DEFAULT_MISSING
    assert inspect.signature(context.ArtifactContext.ensure_runs).parameters["missing"].default == "skip"
    assert reproduce_cli.DEFAULT_MISSING is context.DEFAULT_MISSING
    seen: dict = {}

    def fake(*args, **kw):
        seen.update(kw)
        return reproduce.BatchResult()

    monkeypatch.setattr(reproduce_cli, "reproduce", fake)
    assert reproduce_cli.main(["--only", "fig2", "--no-estimate"]) == 0
    assert seen["missing"] == "skip" and seen["estimate"] is False


@pytest.mark.slow
def test_train_missing_trains_with_a_progress_line_per_run(tmp_path, capsys):
    grid = planning.MissingGrid("pendulum", "prolonged", "smoke", 1, [("fifo", 0)], ["fig12"], {"fig12": (1, 1)})
    [summary] = training.train_missing(grid, results=tmp_path, workers=2)
    rid = run_id(load_config("pendulum", "prolonged", "smoke").to_dict(), "fifo", 0)
    assert summary["run_id"] == rid and ResultsStore(tmp_path).is_complete(rid)
    captured = capsys.readouterr()
    assert "[1/1] pendulum/prolonged/fifo/seed0/smoke done in" in captured.out
    assert "1200/1200" in captured.err and "step/s" in captured.err  # tqdm: steps, steps/s, time left


def test_a_notebook_that_finds_no_run_is_skipped_by_its_error_type(tmp_path, monkeypatch):
    """The kernel's NoRunsError reaches the batch by its class name: skipped under ``skip``, failed otherwise."""
    import papermill

    def no_runs(*args, **kw):
        raise papermill.PapermillExecutionError(cell_index=1, exec_count=1, source="ctx.ensure_runs()",
                                                ename=NoRunsError.__name__, evalue="no run of pendulum", traceback=[])

    monkeypatch.setattr(papermill, "execute_notebook", no_runs)
    kw = dict(profile="smoke", seeds="0", figures=tmp_path / "fig", results=tmp_path / "res",
              shipped=tmp_path / "none", progress=False, estimate=False)
    [skipped] = reproduce.reproduce(["fig5"], missing="skip", **kw)
    assert skipped.status == "skipped" and skipped.error == reproduce.NO_RUN_YET
    monkeypatch.setattr(papermill, "execute_notebook", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
    [failed] = reproduce.reproduce(["fig5"], missing="skip", **kw)
    assert failed.status == "failed" and "RuntimeError: boom" in failed.error


def test_ensure_runs_raises_no_runs_error_when_nothing_exists(tmp_path):
    ctx = open_artifact("fig12", env="pendulum", setting="prolonged", profile="smoke", seeds="0", buffers="fifo",
                        figures=tmp_path / "fig", results=tmp_path / "res", shipped=tmp_path / "none")
    with pytest.raises(NoRunsError, match="no run of pendulum / prolonged"):
        ctx.ensure_runs(missing="skip", progress=False)
    assert issubclass(NoRunsError, RuntimeError)


def test_describe_missing_heads_the_list_by_the_runs_state(tmp_path):
    grid = planning.MissingGrid("pendulum", "prolonged", "smoke", 1, [("fifo", 0)], ["fig12"], {"fig12": (1, 1)})
    text = {state: planning.describe_missing({grid.key: grid}, {}, results=tmp_path, workers=1, state=state)
            for state in planning.MISSING_HEADS}
    assert text["missing"].startswith("Missing: 1 runs") and "MISSING=train" in text["missing"]
    assert text["trained"].startswith("Trained: 1 runs") and "MISSING=train" not in text["trained"]
    assert text["not_trained"].startswith("Not trained (the default MISSING=skip")
    assert "1 grids, no cost estimate" in text["missing"] and "about 0 min" not in text["missing"]  # no cost given
    with pytest.raises(ValueError, match="state must be one of"):
        planning.describe_missing({grid.key: grid}, {}, results=tmp_path, workers=1, state="later")


@pytest.mark.parametrize("flag", ["--figures", "--results"])
@pytest.mark.parametrize("under", [False, True])
def test_a_file_given_for_a_folder_is_refused_before_any_notebook(flag, under, monkeypatch, tmp_path, capsys):
    def never(*args, **kw):
        raise AssertionError("nothing is planned or run when a folder option names a file")

    monkeypatch.setattr(reproduce, "plan_missing", never)
    afile = tmp_path / "afile"
    afile.write_text("x")
    bad = afile / "sub" if under else afile
    folders = {"--figures": str(tmp_path / "figs"), "--results": str(tmp_path / "res"), flag: str(bad)}
    with pytest.raises(SystemExit) as exc:
        reproduce_cli.main(["--only", "fig5", "--profile", "smoke", "--no-estimate",
                            *[x for kv in folders.items() for x in kv]])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(f"error: {flag} {bad}: not a folder") and err.endswith("; pass a folder\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["afile"] and afile.read_text() == "x"


@pytest.mark.parametrize("given", ["afile", "nope"])
def test_a_shipped_folder_that_is_not_one_is_refused_before_any_notebook(given, monkeypatch, tmp_path, capsys):
    """Before: fig10 "skipped: no run exists yet", with a sweep that would train the shipped runs again."""
    monkeypatch.setattr(reproduce, "plan_missing", lambda *a, **kw: pytest.fail("nothing may be planned"))
    (tmp_path / "afile").write_text("x")
    with pytest.raises(SystemExit) as exc:
        reproduce_cli.main(["--only", "fig10", "--no-estimate", "--figures", str(tmp_path / "figs"),
                            "--results", str(tmp_path / "res"), "--shipped", str(tmp_path / given)])
    assert exc.value.code == 2
    what = "is a file" if given == "afile" else "does not exist"
    says = f"error: --shipped {tmp_path / given}: {what}; pass the folder that holds the runs\n"
    assert capsys.readouterr().err == says
