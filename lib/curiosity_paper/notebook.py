"""The first call of every notebook: its parameters checked, and what each notebook reads from them.

Every notebook in ``notebooks/`` starts with :func:`start`, which validates the parameters
(:func:`curiosity_paper.context.open_artifact`, so a bad one fails in the notebook's first cell with the
allowed values), prints a one-line header and hands back the context with the resolved configuration,
its schedule and the test tasks' labels, so no notebook derives them again::

    ctx, cfg, schedule, task_labels = notebook.start(artifact_id, env=env, setting=setting, ...)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from curiosity_paper import views
from curiosity_paper.context import ArtifactContext, open_artifact
from curiosity_replay.experiments.config import RunConfig
from curiosity_replay.tasks.schedules import Schedule


@dataclass(frozen=True)
class NotebookStart:
    """What a notebook works with, from :func:`start`; unpacks as ``ctx, cfg, schedule, task_labels``.

    Attributes:
        ctx: the validated parameters, the run grid and the output writers.
        cfg: the resolved configuration of (env, setting, profile), ``ctx.config``.
        schedule: the configuration's task schedule (change points, phases, snapshot and evaluation times).
        task_labels: the test tasks' axis labels (:func:`curiosity_paper.views.task_labels`).
        header: the line :func:`start` printed: id, experiment, profile, seeds and buffers.
    """

    ctx: ArtifactContext
    cfg: RunConfig
    schedule: Schedule
    task_labels: list[str]
    header: str

    def __iter__(self) -> Iterator[Any]:
        """``ctx, cfg, schedule, task_labels``: the names every notebook uses (the header is printed)."""
        return iter((self.ctx, self.cfg, self.schedule, self.task_labels))


def start(artifact_id: str, *, env: str = "pendulum", setting: str = "prolonged", **options: Any) -> NotebookStart:
    """Open a notebook's artifact and print its header line.

    Args:
        artifact_id: names the outputs (``figures/<artifact_id>.png``).
        env, setting: the experiment; a notebook that draws no runs keeps the defaults ``pendulum`` /
            ``prolonged``, whose configuration names its sidecar.
        **options: the notebook's other parameters that
            :func:`curiosity_paper.context.open_artifact` takes (``profile``, ``seeds``, ``buffers``,
            ``figures``, ``results``, ``shipped``, ``workers``), passed on as they are.

    Returns:
        The :class:`NotebookStart` of the artifact.

    Raises:
        ValueError: a parameter out of range, with the allowed values.
        TypeError: an option ``open_artifact`` does not take.
    """
    ctx = open_artifact(artifact_id, env=env, setting=setting, **options)
    cfg = ctx.config
    header = (f"{artifact_id}: {ctx.env} / {ctx.setting}, profile {ctx.profile}, seeds {ctx.seeds}, "
              f"buffers {ctx.buffers}")
    print(header)
    return NotebookStart(ctx, cfg, cfg.schedule, views.task_labels(cfg), header)
