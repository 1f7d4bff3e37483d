"""Env steps per second of each environment on this machine, with and without the curiosity ensemble.

For each env, a timed probe of a real run (:func:`curiosity_paper.planning.probe_speed`: SAC updates, one
torch thread, after the buffer holds one batch) with FIFO (SAC alone) and with HRBTS (SAC plus the curiosity
ensemble of the profile), and the seconds of one evaluation; then the wall time of one prolonged run of the
profile that these give. Prints a Markdown table (the README's cost figures) and, with ``--json``, one JSON
object per line. A probe is seconds long: another process on the same core slows it, so run it on an idle
core (or say what ran beside it).

Usage: .venv/bin/python paper/checks/env_speed.py [--profile quick] [--seconds 20] [--json] [ENV ...]
"""

from __future__ import annotations

import argparse
import json

from curiosity_paper.planning import probe_speed
from curiosity_replay.experiments.config import load_config
from curiosity_replay.tasks.schedules import ENVS


def measure(env: str, profile: str, seconds: float) -> dict[str, float | str]:
    """The two probes of ``env`` and what one prolonged run of ``profile`` costs at their speeds."""
    cfg = load_config(env, "prolonged", profile)
    n_evals = cfg.total_steps // cfg.eval_interval + 1
    row: dict[str, float | str] = {"env": env, "profile": profile, "total_steps": cfg.total_steps,
                                   "curiosity_members": cfg.curiosity.members}
    for name, buffer in (("sac", "fifo"), ("sac_curiosity", "hrbts")):
        probe = probe_speed(env, profile, probe_s=seconds, buffer=buffer)
        row[f"{name}_steps_per_s"] = round(probe.steps_per_s, 1)
        row["eval_s"] = round(probe.eval_s, 1)
        row[f"{name}_run_h"] = round((cfg.total_steps / probe.steps_per_s + n_evals * probe.eval_s) / 3600, 2)
    return row


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("envs", nargs="*", default=list(ENVS), choices=list(ENVS), metavar="ENV")
    parser.add_argument("--profile", default="quick")
    parser.add_argument("--seconds", type=float, default=20.0, help="timed seconds per probe (default 20)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = [measure(env, args.profile, args.seconds) for env in args.envs]
    if args.json:
        print("\n".join(json.dumps(r) for r in rows))
        return 0
    print(f"| env ({args.profile}) | T | SAC steps/s | + curiosity steps/s (members) | s per evaluation | "
          "run h, SAC | run h, + curiosity |")
    print("|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['env']} | {r['total_steps']:,} | {r['sac_steps_per_s']} | {r['sac_curiosity_steps_per_s']} "
              f"({r['curiosity_members']}) | {r['eval_s']} | {r['sac_run_h']} | {r['sac_curiosity_run_h']} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
