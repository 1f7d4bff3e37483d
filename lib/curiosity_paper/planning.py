"""The runs the selected manifest entries need that no store holds, the commands that train them, and their cost.

:func:`plan_missing` looks every run up by its id (no training, no table loading); :class:`MissingGrid`
groups the missing runs of one (env, setting, profile) into sweep commands over exactly those runs;
:func:`probe_speed` times a short probe of a real run on this machine, which :func:`estimate_cost` turns
into seconds per run; :func:`describe_missing` says all of it in a few lines.
"""

from __future__ import annotations

import json
import shlex
import sys
import tempfile
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from curiosity_paper.context import batch_seconds, parse_seed_list
from curiosity_paper.manifest import Artifact
from curiosity_replay import paths
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, run_id
from curiosity_replay.experiments.runner import Experiment, RunSpec
from curiosity_replay.experiments.sweep import parse_buffers
from curiosity_replay.tasks.schedules import check_env_setting


@dataclass
class MissingGrid:
    """The runs of one (env, setting, profile) that no store holds, and the entries that need them.

    ``runs`` are (buffer, seed) pairs; :meth:`commands` groups them into sweeps over exactly those runs
    (a sweep only skips runs of its own ``--results`` store, so a command over the whole grid would
    train the shipped runs again).
    """

    env: str
    setting: str
    profile: str
    total_runs: int
    runs: list[tuple[str, int]] = field(default_factory=list)
    artifacts: list[str] = field(default_factory=list)
    #: artifact id -> (runs it lacks, runs it needs)
    needed: dict[str, tuple[int, int]] = field(default_factory=dict)

    @property
    def key(self) -> str:
        return f"{self.env}/{self.setting}/{self.profile}"

    def groups(self) -> list[tuple[list[str], list[int]]]:
        """(buffers, seeds) rectangles covering :attr:`runs` exactly: buffers that miss the same seeds."""
        by_buffer: dict[str, list[int]] = {}
        for buffer, seed in self.runs:
            by_buffer.setdefault(buffer, []).append(seed)
        by_seeds: dict[tuple[int, ...], list[str]] = {}
        for buffer, seeds in by_buffer.items():
            by_seeds.setdefault(tuple(sorted(seeds)), []).append(buffer)
        return [(buffers, list(seeds)) for seeds, buffers in by_seeds.items()]

    def commands(self, results: Path, workers: int) -> list[str]:
        return [f"{cli_prefix()} sweep --env {self.env} --setting {self.setting} --buffers {','.join(b)} "
                f"--seeds {_seed_spec(seeds)} --profile {self.profile} --workers {workers} --results {_shown(results)}"
                for b, seeds in self.groups()]


def cli_prefix() -> str:
    """How this program is called: ``curiosity-replay`` when installed, else ``<python> -m curiosity_replay``."""
    if paths.source_checkout() is None and Path(sys.argv[0]).name == "curiosity-replay":
        return "curiosity-replay"
    return f"{shlex.quote(_shown(Path(sys.executable)))} -m curiosity_replay"


def _shown(p: Path) -> str:
    """``p`` relative to the working directory when it lies below it (shorter commands), else absolute."""
    try:
        return str(Path(p).absolute().relative_to(Path.cwd()))
    except ValueError:
        return str(p)


def _seed_spec(seeds: Sequence[int]) -> str:
    """[0, 1, 2, 5] -> ``0-2,5`` (what ``--seeds`` parses)."""
    parts, run = [], [seeds[0]]
    for s in seeds[1:]:
        if s == run[-1] + 1:
            run.append(s)
        else:
            parts.append(run)
            run = [s]
    parts.append(run)
    return ",".join(f"{r[0]}-{r[-1]}" if len(r) > 1 else str(r[0]) for r in parts)


def plan_missing(selected: Sequence[Artifact], *, profile: str, seeds: str, results: Path,
                 shipped: Path) -> dict[str, MissingGrid]:
    """Every run the ``selected`` entries need that neither ``shipped`` nor ``results`` holds, by grid key.

    Looks runs up by their run id only (no training, no table loading), so it takes a second.
    """
    stores = [ResultsStore(shipped), ResultsStore(results)]
    grids: dict[str, MissingGrid] = {}
    configs: dict[str, dict[str, Any]] = {}
    for art in selected:
        params = art.parameters
        if not art.needs_runs or "env" not in params:
            continue
        env, setting = check_env_setting(params["env"], params["setting"])
        key = f"{env}/{setting}/{profile}"
        if key not in configs:  # one resolution per grid: RunSpec.run_id of a run without overrides
            configs[key] = load_config(env, setting, profile).to_dict()
        grid_runs = [(b, s) for b in parse_buffers(params.get("buffers", "all"))
                     for s in parse_seed_list(params.get("seeds", seeds))]
        todo = [(b, s) for b, s in grid_runs
                if not any(st.is_complete(run_id(configs[key], b, s)) for st in stores)]
        grid = grids.setdefault(key, MissingGrid(env, setting, profile, len(grid_runs)))
        grid.total_runs = max(grid.total_runs, len(grid_runs))
        grid.runs.extend(r for r in todo if r not in grid.runs)
        if todo:
            grid.artifacts.append(art.id)
            grid.needed[art.id] = (len(todo), len(grid_runs))
    return {k: g for k, g in grids.items() if g.runs}


@dataclass(frozen=True)
class CostEstimate:
    """Seconds of one run of (env, setting, profile) on this machine, one torch thread (``run_s``), and the
    sentence that says how they were found (``source``: the probe's rate and evaluation time, and what
    finished runs recorded)."""

    run_s: float
    source: str


@dataclass(frozen=True)
class Probe:
    """What a timed probe of one env and profile measured: env steps per second with SAC and curiosity
    updates (``steps_per_s``), over how many timed steps (``steps``), and seconds per evaluation (``eval_s``).
    :func:`estimate_cost` turns it into a :class:`CostEstimate` per setting."""

    steps_per_s: float
    steps: int
    eval_s: float


def probe_speed(env: str, profile: str, *, probe_s: float = 4.0, buffer: str = "hrbts") -> Probe:
    """Time a short probe of a real run of ``env`` under ``profile`` on this machine, one torch thread.

    The probe builds the run (prolonged setting; by default HRBTS: SAC plus the curiosity ensemble, the
    dearest per step; ``buffer="fifo"`` times SAC alone), fills the buffer to one batch and makes 10 updates
    without timing, then times the updates for about ``probe_s`` seconds, and env steps of a deterministic
    policy for the evaluations (SPEC §3.11). The cost per step does not depend on the setting. Nothing is
    stored.
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as a sweep worker runs
    try:
        with tempfile.TemporaryDirectory() as tmp:
            exp = Experiment(RunSpec(env, "prolonged", buffer, 0, profile), ResultsStore(tmp))
            cfg = exp.cfg
            # Fill one batch and make a few untimed updates (torch's first calls allocate and dispatch).
            while exp.t < min(cfg.batch_size + 10, cfg.total_steps - 1):
                exp.step()
            start, steps = time.perf_counter(), 0
            while exp.t < cfg.total_steps - 1 and (steps < 20 or time.perf_counter() - start < probe_s):
                exp.step()
                steps += 1
            rate = steps / max(time.perf_counter() - start, 1e-9)
            eval_s = _time_evaluation(exp)
    finally:
        torch.set_num_threads(threads)
    return Probe(rate, steps, eval_s)


def estimate_cost(env: str, setting: str, profile: str, probe: Probe,
                  stores: Sequence[ResultsStore] = ()) -> CostEstimate:
    """One run of (env, setting, profile): ``total_steps / steps_per_s`` plus one evaluation per
    ``eval_interval``, from ``probe``. Finished runs in ``stores`` of the same env and profile are quoted
    beside it (their ``wall_time_s`` in run.json, from the machine that trained them)."""
    cfg = load_config(env, setting, profile)
    n_evals = cfg.total_steps // cfg.eval_interval + 1
    run_s = cfg.total_steps / probe.steps_per_s + n_evals * probe.eval_s
    source = (f"timed probe on this machine now: {probe.steps} env steps with SAC + curiosity updates at "
              f"{probe.steps_per_s:.1f} steps/s (1 thread), {probe.eval_s:.1f} s per evaluation x {n_evals}, "
              f"{cfg.total_steps} steps per run")
    recorded = _recorded_rates(env, profile, stores)
    if recorded:
        source += (f"; {len(recorded)} finished {env}/{profile} runs in the stores recorded a median "
                   f"{float(np.median(recorded)):.0f} steps/s (run.json wall_time_s, the machine that trained them)")
    return CostEstimate(run_s, source)


def _time_evaluation(exp: Any, steps: int = 20) -> float:
    """Seconds of one evaluation (SPEC §3.11: every test episode stepped for ``episode_steps``), from ``steps``
    timed deterministic steps of the probe's own env: building the evaluation envs of Meta-World alone
    takes about a minute on a loaded 2-core machine, and one env step costs the same in any of them."""
    cfg = exp.cfg
    n_envs = len(exp.schedule.test_values) * cfg.eval_episodes
    obs = exp.env.reset(seed=0)[0]
    start = time.perf_counter()
    for _ in range(steps):
        action = exp.agent.act(np.asarray(obs, np.float32)[None], deterministic=True)[0]
        obs, _, term, trunc, _ = exp.env.step(action)
        if term or trunc:
            obs = exp.env.reset()[0]
    return (time.perf_counter() - start) / steps * cfg.episode_steps * n_envs


def _recorded_rates(env: str, profile: str, stores: Sequence[ResultsStore]) -> list[float]:
    rates = []
    for store in stores:
        root = Path(store.root)
        for meta_path in root.glob("*/run.json") if root.is_dir() else ():
            try:
                meta = json.loads(meta_path.read_text())
                if meta.get("env") == env and meta.get("profile") == profile and meta.get("wall_time_s"):
                    rates.append(meta["config"]["total_steps"] / meta["wall_time_s"])
            except (OSError, ValueError, KeyError, TypeError):
                continue  # a run being written, or not a run: it only informs the estimate
    return rates


def fmt_s(seconds: float) -> str:
    """``74 min`` below an hour and a half, ``2.3 h`` from there on."""
    return f"{seconds / 3600:.1f} h" if seconds >= 5400 else f"{seconds / 60:.0f} min"


def wall_seconds(run_s: Sequence[float], workers: int) -> float:
    """Seconds until ``workers`` parallel workers end runs of ``run_s`` seconds each, every run going, in order,
    to the worker that is free first (as a campaign and a sweep hand them out): never less than the longest run."""
    free = [0.0] * max(workers, 1)
    for seconds in run_s:
        free[free.index(min(free))] += seconds
    return max(free)


#: What :func:`describe_missing` says of the runs it lists, by their state: ``missing`` before a batch,
#: ``trained`` after ``MISSING=train``, ``not_trained`` after the default ``MISSING=skip``.
MISSING_HEADS: dict[str, str] = {
    "missing": "Missing",
    "trained": "Trained",
    "not_trained": "Not trained (the default MISSING=skip; entries were drawn from the runs that exist)",
}


def describe_missing(grids: Mapping[str, MissingGrid], costs: Mapping[str, CostEstimate], *, results: Path,
                     workers: int, state: str = "not_trained") -> str:
    """The list of grids with missing runs: entries, count, exact commands and the estimated cost.

    ``state`` (a key of :data:`MISSING_HEADS`) heads the list; unless the runs were ``trained``, it ends with
    how to train them.
    """
    if state not in MISSING_HEADS:
        raise ValueError(f"state must be one of {', '.join(MISSING_HEADS)}; got {state!r}")
    if not grids:
        return "Every run the selected entries need exists: nothing to train."
    total = sum(batch_seconds(len(g.runs), costs[k].run_s, workers) for k, g in grids.items() if k in costs)
    n = sum(len(g.runs) for g in grids.values())
    head = MISSING_HEADS[state]
    unknown = sum(k not in costs for k in grids)
    cost_text = (f"about {fmt_s(total)} on {workers} workers on this machine" if not unknown else
                 "no cost estimate" if unknown == len(grids) else
                 f"about {fmt_s(total)} on {workers} workers on this machine for the {len(grids) - unknown} grids "
                 f"with an estimate")
    lines = [f"{head}: {n} runs in {len(grids)} grids, {cost_text}"]
    for key, grid in grids.items():
        cost = costs.get(key)
        est = (f"~{fmt_s(cost.run_s)} per run, ~{fmt_s(batch_seconds(len(grid.runs), cost.run_s, workers))} "
               f"on {workers} workers" if cost else "no estimate")
        lines.append(f"  {key}: {len(grid.runs)} of {grid.total_runs} runs missing, needed by "
                     f"{', '.join(grid.artifacts)}; {est}")
        lines.extend(f"    {c}" for c in grid.commands(results, workers))
        if cost:
            lines.append(f"    estimate: {cost.source}")
    if state != "trained":
        lines.append("Train them all with `make reproduce MISSING=train` (or `reproduce --missing train`), or run the "
                     "commands above (on a cluster: add --executor ray --address auto); the next `make reproduce` "
                     "finds the runs.")
    return "\n".join(lines)

