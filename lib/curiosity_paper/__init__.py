"""The reproducible artifact of Pathmanathan, Díaz-Rodríguez, Del Ser (2023), built on ``curiosity_replay``.

* :mod:`curiosity_paper.reproduce`: the manifest (``paper/artifacts.toml``), the notebook context, papermill
  execution of every figure and table;
* :mod:`curiosity_paper.views`: the per-figure data the notebooks draw (runs -> tidy frames);
* :mod:`curiosity_paper.plots`: the figures;
* :mod:`curiosity_paper.report`: ``paper/REPRODUCTION.md``, a verdict per claim;
* :mod:`curiosity_paper.render`: headless MuJoCo rendering (Fig. 9).

``python -m curiosity_paper reproduce|report`` (and ``run`` / ``sweep``, forwarded to the library's CLI).
The library never imports this package.
"""
