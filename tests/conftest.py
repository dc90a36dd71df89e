"""Fixtures shared across test modules."""

from __future__ import annotations

import os
import sys

# The suite runs as two processes on the two cores (README: -n 2): one BLAS thread each, set before numpy
# loads its OpenBLAS (and inherited by the Dask workers the fleet tests start). With the default two, the
# threads of one process spun against the other's: the suite's tests took 403-419 s of time against 340 s.
# The designs run on one BLAS thread anyway (frdsynth._threads.one_blas_thread): their results are the same.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
# Byte-code caches on, for this process and the processes it starts (CLI runs, Dask workers): with
# PYTHONDONTWRITEBYTECODE set, as on the CI machine, every process compiled the package and pytest rewrote
# every test module anew; collecting the suite took 6.9 s a process against 4.1 s with the caches.
sys.dont_write_bytecode = False
os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
if "numpy" in sys.modules:  # (loaded first by a plugin: limit the libraries it loaded)
    from threadpoolctl import threadpool_limits

    threadpool_limits(1, user_api="blas")

import pytest  # noqa: E402

from _fleet_shared import local_client


@pytest.fixture(scope="session", autouse=True)
def solver_kernels_compiled():
    """The structured solver's kernels compiled (or loaded from numba's cache) before the first test: a
    tiny solve compiles every serial kernel the designs use. In a fresh clone, the CLI runs and the Dask
    workers that the tests start then load them from the cache; each of them compiled them again, ~9 s,
    when it started before a test process had written the cache."""
    from _synthetic import random_synthesis_problem
    from frdsynth.solvers.base import SolverSettings, get_backend

    get_backend("ipm").solve(random_synthesis_problem(7, 12, 8, seed=1, factored=True, points=3), SolverSettings())


@pytest.fixture(scope="session")
def dask_cluster():
    """One local cluster of 2 single-threaded worker processes (with nannies) per test process, for the
    fleet tests that only need a scheduler (starting one and warming its workers took 4-6 s a module);
    a test that must see a scheduler go away starts its own (:func:`_fleet_shared.local_client`)."""
    with local_client(2) as (client, cluster):
        yield client, cluster
