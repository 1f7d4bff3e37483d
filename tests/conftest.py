"""Fixtures shared across test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory):
    """One results directory for every smoke-profile run of the session: the end-to-end grid of
    test_experiment fills it and the notebook smoke tests reuse those runs instead of training twice."""
    return tmp_path_factory.mktemp("smoke_results")


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Under pytest-xdist (``make test``), every test that reads the session's smoke runs goes to one
    worker process (``--dist loadgroup``), so the grid trains once and the notebooks reuse it."""
    for item in items:
        if "smoke_results" in getattr(item, "fixturenames", ()):
            item.add_marker(pytest.mark.xdist_group("smoke_results"))
