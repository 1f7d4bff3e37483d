"""``python -m curiosity_paper <command> ...``: see :mod:`curiosity_paper.cli`."""

from curiosity_paper.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
