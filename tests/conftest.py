"""Fixtures shared across test modules."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def smoke_results(tmp_path_factory):
    """One results directory for every smoke-profile run of the session: the end-to-end grid of
    test_experiment fills it and the notebook smoke tests reuse those runs instead of training twice."""
    return tmp_path_factory.mktemp("smoke_results")
