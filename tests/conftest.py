"""Fixtures shared across test modules."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory: pytest.TempPathFactory):
    """One results directory for every smoke-profile run of the test session: the end-to-end grid of
    test_experiment fills it and the notebook smoke tests reuse those runs instead of training twice.

    Under pytest-xdist (``make test``: one worker process per test module at a time) the directory is
    shared by the workers: a run another worker is training is waited for through its run lock, not
    trained again, so each smoke run trains once whichever worker asks first."""
    base = tmp_path_factory.getbasetemp()
    if os.environ.get("PYTEST_XDIST_WORKER"):
        base = base.parent  # the workers' basetemps (popen-gw0, popen-gw1) share this parent
    path = base / "smoke_results"
    path.mkdir(exist_ok=True)
    return path
