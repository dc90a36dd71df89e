"""Fixtures shared across test modules."""

from __future__ import annotations

import pytest

from _fleet_shared import local_client


@pytest.fixture(scope="session")
def dask_cluster():
    """One local cluster of 2 single-threaded worker processes (with nannies) per test process, for the
    fleet tests that only need a scheduler (starting one and warming its workers took 4-6 s a module);
    a test that must see a scheduler go away starts its own (:func:`_fleet_shared.local_client`)."""
    with local_client(2) as (client, cluster):
        yield client, cluster
