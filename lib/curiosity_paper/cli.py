"""Command line of the paper artifact: ``python -m curiosity_paper <command> ...`` (also ``curiosity-replay``).

Commands:
    reproduce       execute the manifest's notebooks with papermill (every figure and table, or --only)
    report          write paper/REPRODUCTION.md: our numbers beside the paper's, a verdict per claim
    campaign        train the runs still to compute (paper/campaign.toml) in priority order; --dry-run lists
                    them with their states and the CPU hours left, --ship moves finished ones to paper/results/
    sizing          whether each profile's first window is long enough for SAC to learn the first task
    run, sweep, compact
                    the library's commands (``python -m curiosity_replay run|sweep|compact``), forwarded

Each command has its own parser: ``python -m curiosity_paper reproduce --help``.
"""

from __future__ import annotations

import sys

from curiosity_paper import campaign, report, reproduce_cli, sizing
from curiosity_replay.experiments import cli as library_cli

COMMANDS = {"reproduce": reproduce_cli.main, "report": report.main, "campaign": campaign.main,
            "sizing": sizing.main}


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper``: the artifact's commands (:data:`COMMANDS`) by name; any other command is
    handed to the library's command line, so one entry point reaches both. Returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in COMMANDS:
        return int(COMMANDS[argv[0]](argv[1:]) or 0)
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__.strip())
        return 0 if argv else 2
    return library_cli.main(argv)


if __name__ == "__main__":
    raise SystemExit(main())
