"""``python -m curiosity_paper reproduce``: the command line of the papermill batch.

It parses the options, runs :func:`curiosity_paper.reproduce.reproduce` with them and prints its closing summary;
``--missing`` defaults to :data:`curiosity_paper.context.DEFAULT_MISSING`, the batch's own default.
"""

from __future__ import annotations

from curiosity_paper.context import DEFAULT_MISSING, MISSING_POLICIES
from curiosity_paper.manifest import FIGURES_DIR, LOCAL_RESULTS_DIR, load_manifest
from curiosity_paper.reproduce import closing_summary, reproduce
from curiosity_replay import paths
from curiosity_replay.experiments.config import available_profiles


def main(argv: list[str] | None = None) -> int:
    """``python -m curiosity_paper reproduce [--only fig10,table5] [--profile quick] [--seeds 0-2]``."""
    import argparse

    parser = argparse.ArgumentParser(prog="python -m curiosity_paper reproduce",
                                     description="Rebuild the paper's figures and tables with papermill.")
    parser.add_argument("--only", default=None, help="comma-separated artifact ids (default: every manifest entry)")
    parser.add_argument("--profile", default="quick", help=f"one of {', '.join(available_profiles())}")
    parser.add_argument("--seeds", default=None, help="e.g. 0-2 (default: 0-2 for quick, 0-7 for paper, 0 for smoke)")
    parser.add_argument("--figures", default=None,
                        help=f"output directory (default: {FIGURES_DIR} for quick, {FIGURES_DIR}/<profile>/ otherwise)")
    parser.add_argument("--results", default=str(LOCAL_RESULTS_DIR),
                        help=f"local results cache (default: {LOCAL_RESULTS_DIR}; ${paths.RESULTS_DIR_ENV} moves it)")
    parser.add_argument("--shipped", default=None, help="shipped results (default: paper/results/)")
    parser.add_argument("--paper-dir", default=None,
                        help=f"paper directory (hyperparams/, profiles/, artifacts.toml; or ${paths.PAPER_DIR_ENV})")
    parser.add_argument("--workers", type=int, default=2, help="parallel training runs (default 2)")
    parser.add_argument("--missing", default=DEFAULT_MISSING, choices=MISSING_POLICIES,
                        help="runs no store holds: skip them (default: draw what exists, print the command and the "
                             "estimated cost of each) or train them (with a progress bar per run)")
    parser.add_argument("--no-estimate", action="store_true",
                        help="do not time a probe run per missing grid (no cost estimate)")
    parser.add_argument("--list", action="store_true", help="print the manifest and exit")
    args = parser.parse_args(argv)
    try:
        if args.paper_dir:
            paths.set_paper_dir(args.paper_dir)
        manifest = load_manifest()
        if args.list:
            for a in manifest.artifacts:
                print(f"{a.id:<8} {a.notebook:<26} {', '.join(a.outputs)}")
            for k, v in manifest.not_reproduced.items():
                print(f"{k:<8} not reproduced: {v}")
            return 0
        ids = [i.strip() for i in args.only.split(",")] if args.only else None
        if args.shipped is not None:  # a mistyped one would read as "no runs yet" and skip every figure
            paths.check_existing_folder("--shipped", args.shipped)
        results = reproduce(ids, profile=args.profile, seeds=args.seeds, figures=args.figures,
                            results=args.results, shipped=args.shipped, workers=args.workers,
                            missing=args.missing, estimate=not args.no_estimate)
    except (ValueError, FileNotFoundError) as err:
        parser.exit(2, f"error: {err}\n")
    print(closing_summary(results, results_dir=paths.resolve(args.results), workers=args.workers))
    return 0 if all(r.status != "failed" for r in results) else 1
