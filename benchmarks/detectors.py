"""``python -m benchmarks detectors``: task separators replayed offline on the recorded curiosity streams.

The scoring rules, the detectors and the goals are :mod:`curiosity_paper.separators`'; this is its command
line. It replays every shipped HRBTS run's stream (``paper/results/``, or ``--results DIR``) through the
paper's SNR rule (each run's own n, k, m) and the scale-free ``logshift`` separator (one ``--arl`` for every
stream), and prints the Markdown table (``--json``: one JSON object) followed by the goals of the
scale-free separator checked against the SNR rows.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from curiosity_paper.separators import MAX_LATENCY, goals, load_streams, render, run_detectors
from curiosity_replay.algos.shift_detector import DEFAULT_ARL, threshold
from curiosity_replay.paths import shipped_results_dir


def main(argv: list[str] | None = None) -> int:
    """``python -m benchmarks detectors``: the table (or ``--json``); 0 on success, 1 without any stream."""
    parser = argparse.ArgumentParser(prog="python -m benchmarks detectors", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--results", type=Path, default=None,
                        help="results folder to read (default: the shipped paper/results/)")
    parser.add_argument("--arl", type=float, default=DEFAULT_ARL,
                        help=f"logshift's nominal in-control ARL in values (default {DEFAULT_ARL:g})")
    parser.add_argument("--max-latency", type=int, default=MAX_LATENCY,
                        help=f"latest credited detection after a change point, steps (default {MAX_LATENCY})")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    args = parser.parse_args(argv)
    try:
        c = threshold(args.arl)
    except ValueError as err:
        parser.error(str(err))
    if args.max_latency < 1:
        parser.error("--max-latency must be >= 1")
    results = args.results if args.results is not None else shipped_results_dir()
    streams = load_streams(results)
    if not streams:
        print(f"no HRBTS run with a detector trace under {results}")
        return 1
    result = run_detectors(streams, args.arl, args.max_latency)
    result.update({"arl": args.arl, "threshold": c, "max_latency": args.max_latency, "results": str(results)})
    result["goals"] = goals(result["rows"])
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(render(result))
    return 0
