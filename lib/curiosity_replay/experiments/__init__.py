"""Running experiments: the resolved configuration (``config``), one resumable run (``runner``), grids of
runs (``sweep``), the results store and provenance (``results``), checkpoints, live logs and the command line
(``cli``: ``python -m curiosity_replay run|sweep``)."""
