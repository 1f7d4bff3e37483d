"""Learning check of ``SACConfig(update="fast")`` beside the default update: does the faster form change
what the runs show?

Two parts, each run for both updates, seed by seed:

* Pendulum (``learn_pendulum``, the full torque range, 15 000 steps at most, evaluation every 1 000): the
  env steps until the mean evaluation return first reaches -250, seeds 0-3;
* the stationary Hopper curve (``paper/checks/hopper_stationary.py``, 100 000 steps, one evaluation every
  5 000), seeds 0-3 (``--hopper``; CPU hours).

The candidate passes where its numbers lie within the spread of the default's seeds. ``--quick`` is the
preliminary version: Pendulum seeds 0 and 1 for ``--steps`` steps (default 3 000) without stopping early,
printing each evaluation. Each result is one JSON line (``--out FILE`` also appends it there).

Usage: .venv/bin/python paper/checks/fast_update_learning.py [--quick] [--hopper] [--seeds 0 1 2 3]
       [--steps N] [--out FILE]
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import sys
from pathlib import Path

from curiosity_replay.experiments.learning import learn_pendulum

UPDATES = ("default", "fast")
THRESHOLD = -250.0


def _emit(row: dict, out: str | None) -> None:
    line = json.dumps(row)
    print(line, flush=True)
    if out:
        with open(out, "a") as f:
            f.write(line + "\n")


def pendulum(seeds: list[int], steps: int, stop: bool, out: str | None) -> None:
    """For each seed, both updates back to back: steps to -250 (or the evaluation curve)."""
    for seed in seeds:
        for update in UPDATES:
            r = learn_pendulum(seed, total_steps=steps, stop_at=THRESHOLD if stop else None, threads=1,
                               update=update)
            _emit({"check": "pendulum", "seed": seed, "update": update, "reached_at": r["reached_at"],
                   "best": r["best"], "evals": r["evals"], "wall_s": round(r["wall_s"], 1)}, out)


def hopper(seeds: list[int], steps: int, out: str | None) -> None:
    """The stationary Hopper curve of both updates per seed (hopper_stationary.main prints JSON lines)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import hopper_stationary

    for seed in seeds:
        for update in UPDATES:
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                hopper_stationary.main(seed, steps, update)
            curve = [json.loads(line) for line in buf.getvalue().splitlines() if line.startswith("{")]
            _emit({"check": "hopper_stationary", "seed": seed, "update": update, "curve": curve}, out)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="preliminary: Pendulum seeds 0 1, --steps steps, no stop")
    p.add_argument("--hopper", action="store_true", help="also the stationary Hopper curve (CPU hours)")
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="default 0 1 2 3 (--quick: 0 1)")
    p.add_argument("--steps", type=int, default=None, help="Pendulum steps (default 15000; --quick 3000)")
    p.add_argument("--hopper-steps", type=int, default=100_000)
    p.add_argument("--out", help="also append each JSON line to this file")
    args = p.parse_args(argv)
    seeds = args.seeds if args.seeds is not None else ([0, 1] if args.quick else [0, 1, 2, 3])
    steps = args.steps if args.steps is not None else (3000 if args.quick else 15_000)
    pendulum(seeds, steps, stop=not args.quick, out=args.out)
    if args.hopper:
        hopper(seeds, args.hopper_steps, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
