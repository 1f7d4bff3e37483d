"""CLI conveniences: ``--set key=value`` overrides on run / sweep, and ``bench --help``."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest

from curiosity_replay.experiments import cli
from curiosity_replay.experiments.runner import RunSpec, run_experiment

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "paper" / "results"


def test_parse_set_reads_toml_values_and_bare_words():
    got = cli.parse_set(["eval_episodes=5", "detector.m=1.25", "mtr.variant=kaplanis", "timeout_terminal=true",
                         "curiosity.weights=[1.0, 0.0, 0.0]", 'schedule_variant = "as_run"'])
    assert got == {"eval_episodes": 5, "detector.m": 1.25, "mtr.variant": "kaplanis", "timeout_terminal": True,
                   "curiosity.weights": (1.0, 0.0, 0.0), "schedule_variant": "as_run"}
    assert cli.parse_set([]) is None


@pytest.mark.parametrize("items, match", [
    (["eval_episodes"], "write KEY=VALUE"),
    (["=3"], "write KEY=VALUE"),
    (["eval_episodes=3", "eval_episodes=4"], "given twice"),
])
def test_parse_set_rejects_malformed_items(items, match):
    with pytest.raises(ValueError, match=match):
        cli.parse_set(items)


def _capture_run(monkeypatch):
    calls = []

    def fake_run_experiment(env, setting, buffer, seed, profile, **kw):
        calls.append(RunSpec(env, setting, buffer, seed, profile, tuple(sorted((kw["overrides"] or {}).items()))))
        return SimpleNamespace(path="x", meta={"wall_time_s": 0.0})

    monkeypatch.setattr("curiosity_replay.experiments.cli.run_experiment", fake_run_experiment)
    return calls


RUN = ["run", "--env", "pendulum", "--setting", "frequent", "--buffer", "hrbts", "--seed", "0", "--profile", "quick"]


def test_run_without_set_keeps_the_shipped_run_id(monkeypatch, tmp_path):
    meta = json.loads((SHIPPED / "00d12ddc48d5e761" / "run.json").read_text())
    assert (meta["env"], meta["setting"], meta["buffer"], meta["seed"], meta["profile"]) == \
        ("pendulum", "frequent", "hrbts", 0, "quick")
    calls = _capture_run(monkeypatch)
    assert cli.main([*RUN, "--results", str(tmp_path)]) == 0
    assert calls[0].run_id() == "00d12ddc48d5e761"


def test_run_with_set_resolves_the_override_and_changes_the_run_id(monkeypatch, tmp_path):
    calls = _capture_run(monkeypatch)
    assert cli.main([*RUN, "--results", str(tmp_path), "--set", "eval_episodes=5", "--set", "detector.k=3000"]) == 0
    spec = calls[0]
    cfg = spec.config()
    assert cfg.eval_episodes == 5 and cfg.detector.k == 3000
    assert spec.run_id() != "00d12ddc48d5e761"
    # A --set equal to the profile's value resolves to the same config, hence the same run id.
    calls.clear()
    assert cli.main([*RUN, "--results", str(tmp_path), "--set", "eval_episodes=3"]) == 0
    assert calls[0].run_id() == "00d12ddc48d5e761"


def test_sweep_passes_the_overrides_to_every_job(monkeypatch, tmp_path):
    seen = []
    monkeypatch.setattr("curiosity_replay.experiments.cli.run_sweep", lambda jobs, **kw: seen.extend(jobs) or [])
    assert cli.main(["sweep", "--env", "pendulum", "--setting", "prolonged", "--buffers", "fifo,hrb", "--seeds", "0-1",
                     "--profile", "smoke", "--results", str(tmp_path), "--set", "eval_episodes=2"]) == 0
    assert len(seen) == 4 and all(dict(j.overrides) == {"eval_episodes": 2} for j in seen)
    assert all(j.spec().config().eval_episodes == 2 for j in seen)


@pytest.mark.parametrize("value, match", [
    ("foo=1", "--set: overrides: unknown key 'foo'; allowed keys: action_limit"),
    ("eval_episodes=many", "eval_episodes"),
    ("detector.m=-1", "detector.m"),
    ("total_steps=10", "cannot be set"),
])
def test_bad_set_fails_like_a_profile_overlay(value, match, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main([*RUN, "--results", str(tmp_path), "--set", value])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert match in err and "Traceback" not in err
    assert not any(tmp_path.iterdir()), "nothing runs when an override is invalid"


def test_bench_help_prints_help():
    out = subprocess.run([sys.executable, "-m", "benchmarks", "--help"], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    assert "usage: python -m benchmarks" in out.stdout and "learner" in out.stdout
    one = subprocess.run([sys.executable, "-m", "benchmarks", "buffers", "--help"], capture_output=True, text=True,
                         cwd=REPO)
    assert one.returncode == 0 and "--capacity" in one.stdout, one.stderr


@pytest.mark.parametrize("command", ["bench", "reproduce", "report"])
def test_commands_of_the_layers_above_say_where_they_went(command, capsys):
    """The library's CLI has run and sweep only; the artifact's and the benchmarks' commands name their home."""
    assert cli.main([command, "--help"]) == 2
    err = capsys.readouterr().err
    assert "not a library command" in err and ("benchmarks" if command == "bench" else "curiosity_paper") in err


def test_paper_dir_option_relocates_the_tables(monkeypatch, tmp_path):
    import shutil

    from curiosity_replay.paths import PAPER_DIR_ENV

    monkeypatch.setenv(PAPER_DIR_ENV, str(SHIPPED.parent))  # recorded, so undone after the test: --paper-dir sets it
    copy = tmp_path / "paper"
    for sub in ("hyperparams", "profiles"):
        shutil.copytree(SHIPPED.parent / sub, copy / sub)
    calls = _capture_run(monkeypatch)
    assert cli.main([*RUN, "--results", str(tmp_path / "r"), "--paper-dir", str(copy)]) == 0
    assert calls[0].run_id() == "00d12ddc48d5e761"  # same tables, same run id
    with pytest.raises(SystemExit) as exc:
        cli.main([*RUN, "--results", str(tmp_path / "r"), "--paper-dir", str(tmp_path / "nowhere")])
    assert exc.value.code == 2


def _refused(argv, capsys):
    """The error line of a command line refused with status 2 (no traceback)."""
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err
    return err


def _never(*args, **kw):
    raise AssertionError("a refused command line must not start any work")


def test_run_refuses_a_seed_no_sweep_could_name(monkeypatch, tmp_path, capsys):
    monkeypatch.setattr("curiosity_replay.experiments.cli.run_experiment", _never)
    argv = [*RUN[:-4], "--seed", "99999999999999", "--profile", "smoke", "--results", str(tmp_path)]
    err = _refused(argv, capsys)
    assert "--seed must be an integer in [0, 4294967295]; got 99999999999999; seeds are 32-bit" in err
    assert not any(tmp_path.iterdir())
    # The library's own entry points share the one bound (validation.MAX_SEED).
    with pytest.raises(ValueError, match="seed must be an integer in"):
        RunSpec("pendulum", "prolonged", "fifo", 2**32)
    with pytest.raises(ValueError, match="seed must be an integer in"):
        run_experiment("pendulum", "prolonged", "fifo", 2**32, "smoke", results=tmp_path, progress=False)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize("command", ["run", "sweep"])
@pytest.mark.parametrize("under", [False, True])
def test_tensorboard_naming_a_file_is_refused_before_any_run(command, under, monkeypatch, tmp_path, capsys):
    monkeypatch.setattr("curiosity_replay.experiments.cli.run_experiment", _never)
    monkeypatch.setattr("curiosity_replay.experiments.cli.make_jobs", _never)
    afile = tmp_path / "afile"
    afile.write_text("x")
    results = tmp_path / "results"
    grid = ["--buffer", "fifo", "--seed", "0"] if command == "run" else ["--buffers", "fifo", "--seeds", "0"]
    tb = afile / "sub" if under else afile
    err = _refused([command, "--env", "pendulum", "--setting", "prolonged", "--profile", "smoke", *grid,
                    "--results", str(results), "--tensorboard", str(tb)], capsys)
    assert f"--tensorboard {tb}: not a folder" in err and "pass a folder" in err
    assert not results.exists() and afile.read_text() == "x"
