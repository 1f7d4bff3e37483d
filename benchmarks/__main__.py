"""``python -m benchmarks {buffers,detectors,learner,sb3_add} [ARGS...]`` from the repository root; the benchmark's
own parser reads ARGS (``python -m benchmarks learner --help``)."""

from __future__ import annotations

import argparse
import sys

from benchmarks import buffers, detectors, learner, sb3_add

BENCHES = {"buffers": buffers.main, "detectors": detectors.main, "learner": learner.main, "sb3_add": sb3_add.main}


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark named first (:data:`BENCHES`) with the remaining arguments; its exit status."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks",
                                     description="Benchmarks against a peer measured in the same run. "
                                                 "`python -m benchmarks <which> --help` lists the options of one.")
    parser.add_argument("which", choices=sorted(BENCHES),
                        help="buffers: insert / sample rates beside Stable-Baselines3's ReplayBuffer; detectors: task "
                             "separators replayed on the recorded curiosity streams beside the paper's SNR rule; "
                             "learner: SAC env steps per second beside Stable-Baselines3's SAC; sb3_add: the SB3 "
                             "adapter's add (with its curiosity) beside SB3's own ReplayBuffer.add")
    parser.add_argument("args", nargs=argparse.REMAINDER, help="options of the benchmark")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    return int(BENCHES[args.which](args.args) or 0)


if __name__ == "__main__":
    raise SystemExit(main())
