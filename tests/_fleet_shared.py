"""Helpers of the fleet tests: a small local Dask cluster, a tiny design preset and generated measured
units.

The tiny preset (order 6, 40 points, 1 H2 step) designs a drive in about 2 s on the 2-core machine; the
tests use 5-6 drives so that a whole fleet run (cluster start, designs, scores, report) takes 20-40 s.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np

import _plants as P
from frdsynth.fleet.tasks import HddFleetPreset

TINY = HddFleetPreset(order=6, points=40, iterations=1)
TINY_CLI = ["--order", "6", "--points", "40", "--iterations", "1"]
# five stage units (gain, flexible mode Hz) around _plants.UNITS
STAGE_UNITS = ((4.0e6, 2300.0), (4.2e6, 2150.0), (3.9e6, 2350.0), (4.1e6, 2250.0), (4.3e6, 2100.0))


@contextlib.contextmanager
def local_client(n_workers: int = 2):
    """A client of a new local cluster of ``n_workers`` single-threaded worker processes (with nannies,
    which restart a killed worker), shut down afterwards."""
    from distributed import Client, LocalCluster

    cluster = LocalCluster(n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=None,
                           silence_logs=50)
    client = Client(cluster)
    try:
        yield client, cluster
    finally:
        client.close()
        cluster.close()


def write_stage_units(directory: Path, monkeypatch, *, poles: int = 2) -> tuple[list[Path], Path]:
    """The five stage units as CSV files (``u1.csv`` ...) on a linear grid (steps of 3.3 Hz at 2.3 kHz: the
    flexible mode resolved) and a spec file (:func:`_plants.stage_spec`) declaring ``poles`` poles at z = 1."""
    monkeypatch.setattr(P, "UNITS", STAGE_UNITS)
    files = P.write_units(directory / "units", 2, P.grid("lin", 1500))
    spec = directory / f"spec{poles}.toml"
    spec.write_text(P.stage_spec(poles))
    return files, spec


def csv_rows(path: Path) -> list[list[str]]:
    return [line.split(",") for line in path.read_text().splitlines()]


def finite(values) -> bool:
    return bool(np.all(np.isfinite(np.asarray(values, dtype=float))))
