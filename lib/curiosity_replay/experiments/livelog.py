"""Live logging: a run's scalars streamed to ``<run dir>/live.csv`` (and TensorBoard) while it trains.

The runner (:class:`~curiosity_replay.experiments.runner.Experiment`) keeps every logged value in its
:class:`~curiosity_replay.experiments.runner.RunLogs` lists and writes the parquet tables only at the end (SPEC §5.1).
:class:`LiveLog` turns what those lists gained since its last :meth:`LiveLog.sync` into rows
``step,tag,value`` appended to the CSV (flushed at once, so ``tail -f`` and pandas can watch it) and, with a
TensorBoard directory, into scalar events of a ``SummaryWriter``. Tags:

* ``eval/return/task<k>``: mean evaluation return over the episodes of test task k (Figs. 12-17, 20-25),
  ``eval/success/task<k>`` for Meta-World;
* ``sac/<q1_loss|q2_loss|pi_loss|alpha_loss|alpha|mean_q>``: the SAC diagnostics (every 1 000 updates);
* ``curiosity/mean``: mean curiosity over each block of ``curiosity_every`` env steps (curiosity runs);
* ``detector/boundary``: one row per detected (or oracle) task boundary at the env time the buffer acts on
  it, the value being the number of sub-reservoirs after it;
* ``composition/task<k>``: share of task k in the long-term part of the buffer (FIFO and MTR: all of it) at
  every snapshot (Figs. 10, 11, 15, 16, 18, 19);
* ``train/episode_return``: return of every training episode, at its last step.

Logging is output only: it reads the lists and the buffer's boundary log and changes no number of the run.
On a resumed run the CSV is rewritten from the checkpoint's logs, i.e. cut back to the checkpointed step
with nothing duplicated or lost, and TensorBoard purges the events after that step (``purge_step``).
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CSV_NAME", "LiveLog", "read_live_csv", "tensorboard_available"]

CSV_NAME = "live.csv"
SAC_TAGS = ("q1_loss", "q2_loss", "pi_loss", "alpha_loss", "alpha", "mean_q")


def tensorboard_available() -> bool:
    """Whether ``torch.utils.tensorboard`` can be imported (it needs the ``tensorboard`` package)."""
    try:
        import torch.utils.tensorboard  # noqa: F401
    except ImportError:
        return False
    return True


def read_live_csv(path: str | os.PathLike[str]) -> Any:
    """The live CSV as a ``pandas.DataFrame`` with columns step, tag, value."""
    import pandas as pd

    return pd.read_csv(path)


class LiveLog:
    """Streams the new entries of a run's logs to a CSV file and, optionally, TensorBoard.

    Args:
        csv_path: the CSV file (the runner uses ``results/<run id>/live.csv``).
        tensorboard_dir: write TensorBoard events here (``None``: CSV only).
        curiosity_every: env steps per ``curiosity/mean`` row.
        with_success: also write ``eval/success/task<k>`` (Meta-World).

    Raises:
        ValueError: ``tensorboard_dir`` is given but the ``tensorboard`` package is not installed.
    """

    def __init__(self, csv_path: str | os.PathLike[str], tensorboard_dir: str | os.PathLike[str] | None = None, *,
                 curiosity_every: int = 1000, with_success: bool = False) -> None:
        if tensorboard_dir is not None and not tensorboard_available():
            raise ValueError("--tensorboard needs the 'tensorboard' package (pinned in environment.lock): install it "
                             "with `pip install --no-deps -r environment.lock`, or leave --tensorboard out")
        self.csv_path = Path(csv_path)
        self.tensorboard_dir = None if tensorboard_dir is None else Path(tensorboard_dir)
        self.curiosity_every = int(curiosity_every)
        self.with_success = with_success
        self.latest_returns: dict[int, float] = {}
        self._cursor: dict[str, int] = defaultdict(int)
        self._file: Any = None
        self._writer: Any = None

    # ------------------------------------------------------------------------------------ life cycle
    def open(self, logs: Any, buffer: Any, step: int, resumed: bool) -> None:
        """Start the stream; a resumed run rewrites the CSV from ``logs`` (all rows up to ``step``)."""
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.csv_path, "w", encoding="utf-8", newline="")  # noqa: SIM115 (kept open: streamed)
        self._file.write("step,tag,value\n")
        if self.tensorboard_dir is not None:
            from torch.utils.tensorboard import SummaryWriter

            # purge_step drops events a killed run wrote after its checkpoint (TensorBoard's resume contract).
            self._writer = SummaryWriter(str(self.tensorboard_dir), purge_step=step + 1 if resumed else None)
        self._cursor.clear()
        # In time order (stable), as they were streamed: per step eval, sac, curiosity, boundary, composition.
        rows = sorted(self._new_rows(logs, buffer), key=lambda row: row[0])
        self._write(rows, to_tensorboard=not resumed)  # a resumed run's rows are in TensorBoard already

    def sync(self, logs: Any, buffer: Any) -> None:
        """Append what ``logs`` (and the buffer's boundary log) gained since the last call, then flush."""
        if self._file is None:
            return
        rows = list(self._new_rows(logs, buffer))
        if rows:
            self._write(rows, to_tensorboard=True)

    def close(self, logs: Any = None, buffer: Any = None) -> None:
        """Write the last partial curiosity block (when ``logs`` is given) and close the files."""
        if self._file is None:
            return
        if logs is not None:
            self.sync(logs, buffer)
            rows = list(self._curiosity_rows(logs, final=True))
            if rows:
                self._write(rows, to_tensorboard=True)
        self._file.close()
        self._file = None
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    # ----------------------------------------------------------------------------------------- rows
    def _write(self, rows: list[tuple[int, str, float]], to_tensorboard: bool) -> None:
        self._file.write("".join(f"{step},{tag},{value!r}\n" for step, tag, value in rows))
        self._file.flush()
        if to_tensorboard and self._writer is not None:
            for step, tag, value in rows:
                self._writer.add_scalar(tag, value, global_step=step)
            self._writer.flush()

    def _take(self, name: str, items: list) -> list:
        """The entries of ``items`` not seen yet under ``name``."""
        start = self._cursor[name]
        self._cursor[name] = len(items)
        return items[start:]

    def _new_rows(self, logs: Any, buffer: Any):
        yield from self._eval_rows(self._take("eval", logs.eval))
        for row in self._take("sac", logs.sac):
            yield from ((int(row[0]), f"sac/{tag}", float(v)) for tag, v in zip(SAC_TAGS, row[1:]))
        yield from self._curiosity_rows(logs, final=False)
        yield from self._boundary_rows(buffer)
        yield from self._composition_rows(self._take("composition", logs.composition))
        for end_step, ret, _length, _task in self._take("episodes", logs.episodes):
            yield int(end_step), "train/episode_return", float(ret)

    def _eval_rows(self, rows: list[tuple]):
        returns: dict[tuple[int, int], list[float]] = defaultdict(list)
        success: dict[tuple[int, int], list[bool]] = defaultdict(list)
        for step, task, _value, _episode, ret, ok in rows:
            returns[(int(step), int(task))].append(float(ret))
            success[(int(step), int(task))].append(bool(ok))
        for (step, task), values in returns.items():
            mean = float(np.mean(values))
            self.latest_returns[task] = mean
            yield step, f"eval/return/task{task}", mean
            if self.with_success:
                yield step, f"eval/success/task{task}", float(np.mean(success[(step, task)]))

    def _curiosity_rows(self, logs: Any, final: bool):
        """One mean per full block of ``curiosity_every`` steps (and the partial last block when ``final``)."""
        values = logs.curiosity  # one row per env step, curiosity first
        done = self._cursor["curiosity"]
        while len(values) - done >= self.curiosity_every or (final and len(values) > done):
            end = min(done + self.curiosity_every, len(values))
            mean = math.fsum(float(v[0]) for v in values[done:end]) / (end - done)
            yield end, "curiosity/mean", mean
            done = end
        self._cursor["curiosity"] = done

    def _boundary_rows(self, buffer: Any):
        if not hasattr(buffer, "boundaries"):
            return
        front = int(getattr(buffer, "front_capacity", 0))
        for _offer, step, n_sub in self._take("boundaries", buffer.boundaries):
            yield int(step) + front, "detector/boundary", float(n_sub)

    @staticmethod
    def _composition_rows(rows: list[tuple]):
        counts: dict[int, dict[int, int]] = defaultdict(lambda: defaultdict(int))
        for step, _part, is_fifo, task, count, _mean_step, _mean_cur in rows:
            if not is_fifo:
                counts[int(step)][int(task)] += int(count)
        for step, per_task in counts.items():
            total = sum(per_task.values())
            for task in sorted(per_task):
                yield step, f"composition/task{task}", per_task[task] / total
