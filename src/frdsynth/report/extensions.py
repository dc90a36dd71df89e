"""The report's extensions: what a block of the design record's ``extensions`` adds to the report.

A plant source or a further check that writes a block registers its part of the report here, under the
block's key (:data:`REGISTRY`, in the order the sections appear): the benchmark (its time-domain sections,
and its model, which rebuilds the plants), the population check of a benchmark design and the
leave-one-out folds of a measured one. Each part is loaded only when a record carries its block, since a
source's part may be heavy (the benchmark's imports :mod:`frdsynth.hdd`). The generic report
(:mod:`.data`, :mod:`.html`) knows them only as :class:`.data.Extension`.
"""

from __future__ import annotations

from typing import Callable

from .data import Extension


def _benchmark() -> Extension:
    from . import hdd_sections

    return hdd_sections.EXTENSION


def _population() -> Extension:
    from . import population

    return _section("population", "population", "Population check", population.section)


def _leave_one_out() -> Extension:
    from . import leave_one_out

    return _section("leave_one_out", "leave-one-out", "Leave-one-out", leave_one_out.section)


def _section(key: str, sid: str, title: str, render: Callable[..., str]) -> Extension:
    """The extension of a block that makes one section of its own: ``render(block, dpi=...)`` -> HTML."""
    return Extension(key, lambda data, *, dpi: [(sid, title, render(data.record["extensions"][key], dpi=dpi))])


# the record's extensions key -> its part of the report
REGISTRY: dict[str, Callable[[], Extension]] = {
    "benchmark": _benchmark,
    "population": _population,
    "leave_one_out": _leave_one_out,
}


def extensions_of(record: dict) -> tuple[Extension, ...]:
    """The registered extensions whose block the record carries, in :data:`REGISTRY`'s order."""
    ext = record.get("extensions") or {}
    return tuple(load() for key, load in REGISTRY.items() if key in ext)
