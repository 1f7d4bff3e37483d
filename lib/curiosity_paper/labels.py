"""Display names of the buffers and environments: the one table every figure, table and report line uses.

It sits below :mod:`curiosity_paper.views`, :mod:`curiosity_paper.plots` and :mod:`curiosity_paper.report`
so that a view (a table, a title) names the buffers without importing the drawing code. The names are
the paper's (Tables 5-9 and the figures' legends), so :func:`curiosity_paper.views.beside_paper` matches
our rows to the paper's reported tables (``paper/reported/*.csv``) by them.
"""

from __future__ import annotations

#: Display name of every buffer id of :data:`curiosity_replay.algos.buffers.BUFFER_NAMES` (tests/test_plots.py
#: checks that the two list the same buffers).
BUFFER_LABELS: dict[str, str] = {"fifo": "FIFO", "hrb": "HRB", "mtr": "MTR", "hrbts": "HRBTS", "hcb": "HCB",
                                 "hcb_ts": "HCB-TS", "oracle": "Oracle"}


def buffer_label(name: str) -> str:
    """Display name of a buffer id (``"hcb_ts"`` -> ``"HCB-TS"``); an id the table lacks is upper-cased."""
    return BUFFER_LABELS.get(name, name.upper())


#: Display name of every environment id of :data:`curiosity_replay.tasks.schedules.ENVS`, as the paper writes it.
ENV_LABELS: dict[str, str] = {"pendulum": "Pendulum", "hopper": "Hopper", "walker2d": "Walker2d",
                              "metaworld": "Meta-World"}


def env_label(env: str) -> str:
    """Display name of an environment id (``"metaworld"`` -> ``"Meta-World"``); an id the table lacks is
    capitalised."""
    return ENV_LABELS.get(env, env.capitalize())
