"""Report sections of the design record's extensions that any plant source may carry (a plant source's own
sections, such as the benchmark's, come with its data): each extension key with a section registers its
title and renderer in :data:`SECTIONS`."""

from __future__ import annotations

from typing import Callable

from . import leave_one_out, population

# extension key -> (section id, title, render(block, dpi=...) -> HTML)
SECTIONS: dict[str, tuple[str, str, Callable[..., str]]] = {
    "population": ("population", "Population check", population.section),
    "leave_one_out": ("leave-one-out", "Leave-one-out", leave_one_out.section),
}


def extension_sections(record: dict, *, dpi: int) -> list[tuple[str, str, str]]:
    """(id, title, html) of the registered sections whose extension the record carries."""
    ext = record.get("extensions") or {}
    return [(sid, title, render(ext[key], dpi=dpi)) for key, (sid, title, render) in SECTIONS.items()
            if isinstance(ext.get(key), dict)]
