"""Command-line interface: ``python -m curiosity_replay <command> ...``.

Commands:
    bench buffers   insert / sample rates of every buffer beside Stable-Baselines3's ReplayBuffer
    bench learner   SAC (and SAC + curiosity) env steps per second beside Stable-Baselines3's SAC
"""

from __future__ import annotations

import argparse
import importlib
import sys

BENCHES = {
    "buffers": "curiosity_replay.bench.buffers",
    "learner": "curiosity_replay.bench.learner",
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = argparse.ArgumentParser(prog="python -m curiosity_replay", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True)
    bench = sub.add_parser("bench", help="performance benchmarks against a peer measured in the same run")
    bench.add_argument("which", choices=sorted(BENCHES), help="what to benchmark")
    args, rest = parser.parse_known_args(argv)
    if args.command == "bench":
        module = importlib.import_module(BENCHES[args.which])
        return int(module.main(rest) or 0)
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
