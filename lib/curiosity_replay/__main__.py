"""``python -m curiosity_replay run|sweep ...``: see :mod:`curiosity_replay.experiments.cli`."""

from curiosity_replay.extras import explain

try:
    from curiosity_replay.experiments.cli import main
except ModuleNotFoundError as err:  # the run machinery is the extra "experiments"
    raise explain(err, "python -m curiosity_replay (runs, sweeps, the results store)") from err

if __name__ == "__main__":
    raise SystemExit(main())
