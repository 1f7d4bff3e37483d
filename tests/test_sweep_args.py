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
