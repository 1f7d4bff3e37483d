"""A notebook that trains its missing runs (``ensure_runs(missing="train")``): every run checkpoints, so that
"interrupt and rerun to resume" holds, and the time it announces says what speed it assumes."""

from __future__ import annotations

import pytest

from curiosity_paper import context


def _notebook(tmp_path, monkeypatch, buffers):
    """A Pendulum prolonged smoke notebook on empty stores whose sweep only records the jobs it is given."""
    handed: list = []
    monkeypatch.setattr(context, "run_sweep", lambda jobs, **kw: handed.extend(jobs) or [])
    ctx = context.open_artifact("figx", env="pendulum", setting="prolonged", profile="smoke", seeds="0-2",
                                buffers=buffers, results=tmp_path / "results", figures=tmp_path / "figures",
                                shipped=tmp_path / "shipped", workers=2)
    return ctx, handed


def _train(ctx) -> None:
    with pytest.raises(RuntimeError, match="did not complete"):  # the recording sweep trains nothing
        ctx.ensure_runs(missing="train", progress=False)


def test_a_notebook_that_trains_checkpoints_every_run(tmp_path, monkeypatch, capsys):
    ctx, handed = _notebook(tmp_path, monkeypatch, ["fifo"])
    _train(ctx)
    every = context.checkpoint_interval(ctx.config.total_steps)
    assert len(handed) == 3 and {job.checkpoint_every for job in handed} == {every}
    out = capsys.readouterr().out
    assert f"checkpointing every {every:,} steps (interrupt and rerun to resume)" in out
    # 3 runs of 1 200 steps on 2 workers: two rounds of 20 s at the assumed speed, which the message names as one.
    assert (f"roughly 1 min at an assumed {context.TYPICAL_STEPS_PER_S} env steps/s per run (Pendulum's speed on "
            "one core") in out
