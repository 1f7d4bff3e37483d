"""``python -m curiosity_replay run|sweep ...``: see :mod:`curiosity_replay.experiments.cli`."""

from curiosity_replay.experiments.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
