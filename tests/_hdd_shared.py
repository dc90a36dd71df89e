"""Helpers for tests that read the benchmark's data files in ../shared (skipped when absent)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[2] / "shared" / "benchmark"


def shared_file(name: str) -> Path:
    p = SHARED / name
    if not p.exists():
        pytest.skip(f"benchmark data {p} not available (shared/ is not beside the repository)")
    return p


def example_json() -> dict:
    return json.loads(shared_file("example_controllers.json").read_text())


def json_controller():
    """The full-precision example controllers Cd_vcm, Cd_pzt from example_controllers.json."""
    from frdsynth.controller import Controller

    d = example_json()
    return Controller.from_ss([tuple(d[n][k] for k in "ABCD") for n in ("Cd_vcm", "Cd_pzt")],
                              d["Cd_vcm"]["Ts"], ("vcm", "pzt"))
