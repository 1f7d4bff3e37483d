"""Command-line interface: ``python -m curiosity_replay <command> ...``.

Commands:
    run             one run: (env, setting, buffer, seed, profile), resumable
    sweep           a grid of runs on a local process pool or a Ray cluster; finished runs are skipped
    bench buffers   insert / sample rates of every buffer beside Stable-Baselines3's ReplayBuffer
    bench learner   SAC (and SAC + curiosity) env steps per second beside Stable-Baselines3's SAC
    reproduce       execute the manifest's notebooks with papermill (every figure and table, or --only)
    report          write paper/REPRODUCTION.md: our numbers beside the paper's, a verdict per claim
"""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHES = {
    "buffers": "curiosity_replay.bench.buffers",
    "learner": "curiosity_replay.bench.learner",
}
#: Commands with their own argument parser; everything after the command name is forwarded.
FORWARDED = {
    "reproduce": "curiosity_replay.reproduce",
    "report": "curiosity_replay.report",
}


def _add_run_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--env", required=True, help="pendulum, hopper, walker2d or metaworld")
    p.add_argument("--setting", required=True, help="prolonged, frequent or sine")
    p.add_argument("--profile", default="quick", help="paper (Appendix B as printed), quick or smoke")
    p.add_argument("--results", default="results", help="results directory (default: results/)")
    p.add_argument("--checkpoint-every", type=int, default=None, metavar="STEPS",
                   help="checkpoint at the first episode end after every STEPS env steps (resumable)")
    p.add_argument("--tensorboard", default=None, metavar="DIR",
                   help="also stream the scalars to TensorBoard under DIR/<run id> (needs tensorboard)")


def _positive(value: int | None, name: str, parser: argparse.ArgumentParser) -> None:
    if value is not None and value < 1:
        parser.error(f"{name} must be >= 1; got {value}")


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in FORWARDED:
        return int(importlib.import_module(FORWARDED[argv[0]]).main(argv[1:]) or 0)
    parser = argparse.ArgumentParser(prog="python -m curiosity_replay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    # add_help=False: `bench learner -h` is forwarded to the benchmark's own parser.
    bench = sub.add_parser("bench", add_help=False,
                           help="performance benchmarks against a peer measured in the same run")
    bench.add_argument("which", choices=sorted(BENCHES), help="what to benchmark")
    for name, helptext in (("reproduce", "rebuild figures and tables with papermill (see reproduce -h)"),
                           ("report", "write paper/REPRODUCTION.md (see report -h)")):
        sub.add_parser(name, help=helptext, add_help=False)
    run = sub.add_parser("run", help="one run")
    _add_run_args(run)
    run.add_argument("--buffer", required=True, help="fifo, hrb, mtr, hrbts, hcb, hcb_ts or oracle")
    run.add_argument("--seed", type=int, required=True)
    run.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    sweep = sub.add_parser("sweep", help="a grid of runs")
    _add_run_args(sweep)
    sweep.add_argument("--buffers", default="all", help="'all' (the paper's five) or a comma-separated list")
    sweep.add_argument("--seeds", default="0-7", help="e.g. 0-7, 0,2,5 (inclusive ranges)")
    sweep.add_argument("--workers", type=int, default=2, help="parallel runs (one torch thread each)")
    sweep.add_argument("--executor", default="local", choices=["local", "ray"])
    sweep.add_argument("--address", default=None, help="Ray cluster address (e.g. ray://host:10001 or auto)")

    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        module = importlib.import_module(BENCHES[args.which])
        return int(module.main(rest) or 0)
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")
    _positive(args.checkpoint_every, "--checkpoint-every", parser)
    try:
        if args.command == "run":
            from curiosity_replay.experiment import run_experiment

            _positive(args.threads, "--threads", parser)
            stored = run_experiment(args.env, args.setting, args.buffer, args.seed, args.profile,
                                    results=args.results, checkpoint_every=args.checkpoint_every,
                                    threads=args.threads, tensorboard=args.tensorboard)
            print(f"{stored.path}  ({stored.meta['wall_time_s']:.1f} s)")
            return 0
        from curiosity_replay.sweep import make_jobs, parse_buffers, parse_seeds, run_sweep

        _positive(args.workers, "--workers", parser)
        jobs = make_jobs(args.env, args.setting, parse_buffers(args.buffers), parse_seeds(args.seeds),
                         args.profile, args.results, args.checkpoint_every, tensorboard=args.tensorboard)
        summaries = run_sweep(jobs, workers=args.workers, executor=args.executor, address=args.address)
        skipped = sum(1 for s in summaries if s.get("skipped"))
        print(f"{len(summaries)} runs in {args.results}: {len(summaries) - skipped} run now, {skipped} already done")
        return 0
    except ValueError as err:
        parser.exit(2, f"error: {err}\n")
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
