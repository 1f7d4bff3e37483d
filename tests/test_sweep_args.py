"""Sweep grid arguments: seed ranges and buffer lists, with clear errors."""

from __future__ import annotations

import subprocess
import sys

import pytest

from curiosity_replay.experiments.sweep import parse_buffers, parse_seeds, run_sweep
from curiosity_replay.extras import MissingExtraError


def test_parse_seeds():
    assert parse_seeds("0-7") == list(range(8))
    assert parse_seeds("0,2,5") == [0, 2, 5]
    assert parse_seeds("3") == [3]
    assert parse_seeds("0-1,4-5") == [0, 1, 4, 5]


@pytest.mark.parametrize("text, match", [
    ("3-1", r"seed range '3-1' runs backwards; write it low-high, e.g. '1-3'"),
    ("-1", r"bad seed spec '-1'"),
    ("a-b", r"bad seed spec 'a-b'"),
    ("1,,2", r"bad seed spec ''"),
    ("0-2,2", r"lists a seed twice"),
])
def test_bad_seed_specs(text, match):
    with pytest.raises(ValueError, match=match):
        parse_seeds(text)


def test_parse_buffers():
    assert parse_buffers("all") == ["fifo", "hrb", "mtr", "hrbts", "hcb"]
    assert parse_buffers("hrb, oracle") == ["hrb", "oracle"]
    with pytest.raises(ValueError, match=r"unknown buffer\(s\) \['lifo'\]; allowed: all, fifo"):
        parse_buffers("hrb,lifo")


def test_bad_executor_and_workers():
    with pytest.raises(ValueError, match="executor must be one of 'local', 'ray'; got 'slurm'"):
        run_sweep([], executor="slurm")
    with pytest.raises(ValueError, match="workers must be an integer >= 1; got 0"):
        run_sweep([], workers=0)


def test_an_address_without_the_ray_executor_is_refused_not_ignored(monkeypatch):
    with pytest.raises(ValueError, match="address 'auto' names a Ray cluster, but the executor is 'local'; add "
                                         "--executor ray"):
        run_sweep([], address="auto")
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    with pytest.raises(MissingExtraError, match=r"the ray executor needs ray.*curiosity_replay\[ray\]"):
        run_sweep([], executor="ray")


def test_the_sweep_cli_refuses_an_address_without_ray_before_training(tmp_path):
    out = subprocess.run([sys.executable, "-m", "curiosity_replay", "sweep", "--env", "pendulum", "--setting",
                          "prolonged", "--profile", "smoke", "--results", str(tmp_path / "r"), "--address", "auto"],
                         capture_output=True, text=True)
    assert out.returncode != 0 and "add --executor ray" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "r").exists()


def test_cli_reports_a_backwards_seed_range_without_a_traceback():
    out = subprocess.run([sys.executable, "-m", "curiosity_replay", "sweep", "--env", "pendulum", "--setting",
                          "prolonged", "--seeds", "3-1"], capture_output=True, text=True)
    assert out.returncode == 2
    assert "seed range '3-1' runs backwards" in out.stderr and "Traceback" not in out.stderr


def test_the_curiosity_thread_reaches_every_job_and_its_run_but_not_the_run_id(tmp_path, monkeypatch):
    from curiosity_replay.experiments import sweep

    plain, threaded = (sweep.make_jobs("pendulum", "prolonged", ["fifo", "hrbts"], [0], "smoke", tmp_path,
                                       curiosity_thread=flag) for flag in (False, True))
    assert [j.curiosity_thread for j in threaded] == [True, True] and not any(j.curiosity_thread for j in plain)
    assert [sweep.job_run_id(j) for j in threaded] == [sweep.job_run_id(j) for j in plain]
    with pytest.raises(ValueError, match="curiosity_thread must be true or false; got 1"):
        sweep.make_jobs("pendulum", "prolonged", ["hrbts"], [0], "smoke", tmp_path, curiosity_thread=1)
    given: dict = {}

    class Stored:
        run_id, meta = "0" * 16, {"wall_time_s": 0.0}

    def fake_run(*args, **kwargs):
        given.update(kwargs)
        return Stored()

    monkeypatch.setattr(sweep, "run_experiment", fake_run)
    sweep.run_job(threaded[1])
    assert given["curiosity_thread"] is True and given["threads"] == 1


def test_run_and_sweep_take_the_curiosity_thread_flag(capsys):
    from curiosity_replay.experiments.cli import main

    for command in ("run", "sweep"):
        with pytest.raises(SystemExit) as info:
            main([command, "--help"])
        assert info.value.code == 0 and "--curiosity-thread" in capsys.readouterr().out
