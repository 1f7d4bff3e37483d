"""The reproducible artifact of Pathmanathan, Díaz-Rodríguez, Del Ser (2023), built on ``curiosity_replay``.

* :mod:`curiosity_paper.manifest`: the manifest (``paper/artifacts.toml``) and the artifact's directories;
* :mod:`curiosity_paper.context`: the notebooks' entry point (``open_artifact``, the runs and outputs of one
  notebook);
* :mod:`curiosity_paper.planning`, :mod:`curiosity_paper.training`: the runs no store holds, their commands and
  cost, and their training with a progress bar per run;
* :mod:`curiosity_paper.reproduce`: papermill execution of every figure and table (its command line:
  :mod:`curiosity_paper.reproduce_cli`);
* :mod:`curiosity_paper.views`: the per-figure data the notebooks draw (runs -> tidy frames);
* :mod:`curiosity_paper.plots`: the figures;
* :mod:`curiosity_paper.report`: ``paper/REPRODUCTION.md``, a verdict per claim;
* :mod:`curiosity_paper.render`: headless MuJoCo rendering (Fig. 9).

``python -m curiosity_paper reproduce|report`` (and ``run`` / ``sweep``, forwarded to the library's CLI).
The library never imports this package.
"""

import importlib.util

from curiosity_replay.extras import missing_extra

#: What every module of the artifact reads or draws with: the ``paper`` extra (MuJoCo comes with it, but
#: only the Hopper, Walker2d and Fig. 9 paths need it, and they name their own extra).
PAPER_MODULES = ("pandas", "pyarrow", "matplotlib", "seaborn")


def _require_paper_extra() -> None:
    """Raise :class:`curiosity_replay.extras.MissingExtraError` naming the ``paper`` extra when one of
    :data:`PAPER_MODULES` is not installed, before any submodule fails with a bare ``No module named``."""
    for module in PAPER_MODULES:
        try:
            found = importlib.util.find_spec(module) is not None
        except (ModuleNotFoundError, ValueError):
            found = False
        if not found:
            raise missing_extra(module, "the paper artifact (curiosity_paper)", extra="paper")


_require_paper_extra()

