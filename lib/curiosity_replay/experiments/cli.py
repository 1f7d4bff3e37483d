"""The library's command line: ``python -m curiosity_replay <command> ...``.

Commands:
    run             one run: (env, setting, buffer, seed, profile), resumable
    sweep           a grid of runs on a local process pool or a Ray cluster; finished runs are skipped
    compact         rewrite finished runs' tables in the current lossless encodings (smaller files, same
                    values, same run ids) and update their sidecars' hashes
    status          where the runs of a results folder stand: finished ones per buffer, and each
                    unfinished one's step, speed, time left and state (training, interrupted, ...)

The paper artifact's commands (``reproduce``, ``report``) are ``python -m curiosity_paper ...`` and the
benchmarks are ``python -m benchmarks buffers|learner`` (from the repository root).
"""

from __future__ import annotations

import argparse
import sys
import time
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from curiosity_replay import paths
from curiosity_replay.experiments.config import load_config
from curiosity_replay.experiments.results import ResultsStore, compact_run
from curiosity_replay.experiments.runner import RunStopped, run_experiment
from curiosity_replay.experiments.status import check_results_folder, folder_status, format_status
from curiosity_replay.experiments.sweep import CURIOSITY_THREAD_HELP, make_jobs, parse_buffers, parse_seeds, run_sweep
from curiosity_replay.extras import MissingExtraError
from curiosity_replay.validation import check_hours, check_seed

#: Commands of the layers above the library, named so that a mistyped call says where they went.
ARTIFACT_COMMANDS = {
    "reproduce": "python -m curiosity_paper reproduce (or make reproduce): the paper artifact's command",
    "report": "python -m curiosity_paper report (or make report): the paper artifact's command",
    "bench": "python -m benchmarks buffers|learner, from the repository root (or make bench)",
}


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="pendulum, hopper, walker2d or metaworld")
    p.add_argument("--setting", required=True,
                   help="prolonged, frequent or sine; the detector controls of claim (g), for HRBTS: "
                        "prolonged_stationary, prolonged_shifted")
    p.add_argument("--profile", default="quick", help="paper (Appendix B as printed), quick or smoke")
    p.add_argument("--results", default=None,
                   help=f"results directory (default: {paths.results_dir()}: results/ in the source checkout, or in "
                        f"the current directory when installed; ${paths.RESULTS_DIR_ENV} moves it)")
    p.add_argument("--paper-dir", default=None,
                   help=f"paper directory with hyperparams/ and profiles/ (default: the checkout's or the installed "
                        f"package's; or ${paths.PAPER_DIR_ENV})")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a config field after the profile, e.g. --set eval_episodes=5 --set detector.k=3000 "
                        "(repeatable; keys and checks as in paper/profiles/*.toml, VALUE in TOML syntax, a bare word "
                        "is a string); the run id follows the resolved config")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="STEPS",
                   help="checkpoint at the first episode end after every STEPS env steps (resumable)")
    p.add_argument("--device", default="cpu",
                   help="where SAC and the curiosity models compute: cpu (default) or cuda; not part of the run id")
    p.add_argument("--tensorboard", default=None, metavar="DIR",
                   help="also stream the scalars to TensorBoard under DIR/<run id> (needs tensorboard)")
    p.add_argument("--curiosity-thread", action="store_true", help=CURIOSITY_THREAD_HELP)


def parse_set(items: list[str]) -> dict[str, Any] | None:
    """``["eval_episodes=5", "mtr.variant=kaplanis"]`` -> ``{"eval_episodes": 5, "mtr.variant": "kaplanis"}``.

    VALUE is read as a TOML value (``5``, ``1.5``, ``true``, ``[1.0, 0.0, 0.0]``, ``"text"``); what is not
    TOML is taken as the string given. Keys are checked by :func:`curiosity_replay.experiments.config.load_config`,
    exactly as the keys of a profile overlay. Arrays become tuples (a run's overrides are hashed).

    Returns:
        ``None`` when no override was given (the run id of the plain profile), else the overrides.

    Raises:
        ValueError: an item without ``=``, an empty key, or a key given twice.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"--set {item!r}: write KEY=VALUE, e.g. --set eval_episodes=5 or --set detector.k=3000")
        if key in out:
            raise ValueError(f"--set {key}: given twice ({out[key]!r} and {raw!r}); give each key once")
        try:
            value = tomllib.loads(f"v = {raw.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            value = raw.strip()
        out[key] = tuple(value) if isinstance(value, list) else value
    return out or None


def set_flags(overrides: Iterable[tuple[str, Any]], prefix: str = "") -> list[str]:
    """The inverse of :func:`parse_set`: ``(("detector", {"k": 300}), ("x", True))`` ->
    ``["detector.k=300", "x=true"]``, each a ``--set`` value that reads back to the same override (a table
    becomes dotted keys, a value its TOML)."""
    out: list[str] = []
    for key, value in overrides:
        if isinstance(value, Mapping):
            out += set_flags(value.items(), f"{prefix}{key}.")
        else:
            out.append(f"{prefix}{key}={_as_toml(value)}")
    return out


def _as_toml(value: Any) -> str:
    """``value`` as the TOML value :func:`parse_set` reads back to it: ``true``, ``1.0``, ``[1.0, 0.0]``,
    ``logshift`` (a string that is not TOML is taken as given)."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, (tuple, list)):
        return "[" + ", ".join(_as_toml(v) for v in value) + "]"
    return str(value)


def _check_overrides(args: argparse.Namespace) -> dict[str, Any] | None:
    """The --set overrides, validated against the (env, setting, profile) like a profile overlay."""
    overrides = parse_set(args.overrides)
    if overrides is not None:
        try:
            load_config(args.env, args.setting, args.profile, overrides)
        except ValueError as err:
            raise ValueError(f"--set: {err}") from None
    return overrides


def _positive(value: int | None, name: str, parser: argparse.ArgumentParser) -> None:
    if value is not None and value < 1:
        parser.error(f"{name} must be >= 1; got {value}")


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_replay``: the library's commands (this module's docstring lists them). An
    artifact command is refused with the one to use instead (2), since the library never imports the
    artifact. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ARTIFACT_COMMANDS:
        print(f"error: {argv[0]} is not a library command; use {ARTIFACT_COMMANDS[argv[0]]}", file=sys.stderr)
        return 2
    parser = argparse.ArgumentParser(prog="python -m curiosity_replay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="one run")
    _add_run_args(run)
    run.add_argument("--buffer", required=True, help="fifo, hrb, mtr, hrbts, hcb, hcb_ts or oracle")
    run.add_argument("--seed", type=int, required=True)
    run.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    run.add_argument("--stop-after", type=float, default=None, metavar="HOURS",
                     help="stop at the first episode end after HOURS hours, with a checkpoint: the same command "
                          "resumes it (a session or a cluster job with a time limit loses nothing)")
    sweep = sub.add_parser("sweep", help="a grid of runs")
    _add_run_args(sweep)
    sweep.add_argument("--buffers", default="all", help="'all' (the paper's five) or a comma-separated list")
    sweep.add_argument("--seeds", default="0-7", help="e.g. 0-7, 0,2,5 (inclusive ranges)")
    sweep.add_argument("--workers", type=int, default=2, help="parallel runs (one torch thread each)")
    sweep.add_argument("--executor", default="local", choices=["local", "ray"])
    sweep.add_argument("--address", default=None, help="Ray cluster address (e.g. ray://host:10001 or auto)")

    compact = sub.add_parser("compact", help="store finished runs' tables in the current lossless encodings")
    compact.add_argument("--results", default=None, help=f"results directory (default: {paths.results_dir()})")
    compact.add_argument("run_ids", nargs="*", metavar="RUN_ID",
                         help="the runs to compact (default: every finished run)")

    status = sub.add_parser("status", help="where the runs of a results folder stand (training, interrupted, ...)")
    status.add_argument("--results", default=None, help=f"results directory (default: {paths.results_dir()})")

    args, rest = parser.parse_known_args(argv)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    if args.command == "compact":
        return _compact(args, parser)
    if args.command == "status":
        return _status(args, parser)
    _positive(args.checkpoint_every, "--checkpoint-every", parser)
    try:
        if args.paper_dir:
            paths.set_paper_dir(args.paper_dir)
        if args.results is None:
            args.results = str(paths.results_dir())
        overrides = _check_overrides(args)
        if args.tensorboard is not None:  # here, not at the first evaluation (a minute in, a run stub left behind)
            paths.check_folder("--tensorboard", args.tensorboard)
        if args.command == "run":
            _positive(args.threads, "--threads", parser)
            check_seed("--seed", args.seed)  # the bound sweep's seed specs have: a run no sweep could name
            limit_h = None if args.stop_after is None else check_hours("--stop-after", args.stop_after)
            stop_at = None if limit_h is None else time.time() + 3600 * limit_h
            try:
                stored = run_experiment(args.env, args.setting, args.buffer, args.seed, args.profile,
                                        results=args.results, checkpoint_every=args.checkpoint_every,
                                        overrides=overrides, threads=args.threads, device=args.device,
                                        tensorboard=args.tensorboard, curiosity_thread=args.curiosity_thread,
                                        stop_at=stop_at)
            except RunStopped as stop:
                print(stop)
                return 0
            print(f"{stored.path}  ({stored.meta['wall_time_s']:.1f} s)")
            return 0
        _positive(args.workers, "--workers", parser)
        jobs = make_jobs(args.env, args.setting, parse_buffers(args.buffers), parse_seeds(args.seeds),
                         args.profile, args.results, args.checkpoint_every, overrides, device=args.device,
                         tensorboard=args.tensorboard, curiosity_thread=args.curiosity_thread)
        summaries = run_sweep(jobs, workers=args.workers, executor=args.executor, address=args.address)
        skipped = sum(1 for s in summaries if s.get("skipped"))
        print(f"{len(summaries)} runs in {args.results}: {len(summaries) - skipped} run now, {skipped} already done")
        return 0
    except (ValueError, FileNotFoundError, MissingExtraError) as err:
        parser.exit(2, f"error: {err}\n")
    return 2


def _status(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``status``: the finished runs per (env, setting, profile), then one line per unfinished run."""
    root = args.results or paths.results_dir()
    try:
        finished, unfinished = folder_status(root)
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"error: {err}\n")
    print(format_status(root, finished, unfinished))
    return 0


def _compact(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    """``compact``: one line per run (bytes before and after), then the total."""
    store = ResultsStore(args.results or paths.results_dir())
    try:
        check_results_folder(store.root)  # as status: a missing folder is a wrong --results, not 0 runs
        rids = args.run_ids or [r.run_id for r in store.runs()]
        before = after = 0
        for rid in rids:
            done = compact_run(store.run_dir(rid))
            before, after = before + done.bytes_before, after + done.bytes_after
            state = "rewritten" if done.rewritten else "already compact"
            print(f"{rid}: {done.bytes_before / 1e6:.2f} MB -> {done.bytes_after / 1e6:.2f} MB ({state})")
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"error: {err}\n")
    print(f"{len(rids)} runs in {store.root}: {before / 1e6:.2f} MB -> {after / 1e6:.2f} MB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
