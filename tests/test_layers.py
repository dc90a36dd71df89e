"""The package's layers, read from the source with ``ast``: every import of ``src/frdsynth`` (module level and
inside functions, ``TYPE_CHECKING`` blocks included), no import cycle between modules, and no module that
imports one of a higher layer.

The layer table comes from STYLE.md ("A proposed layout": ground floor ``frd.py``, ``controller.py`` (and
the errors); above them the specification, the files and the closed-loop analysis; then the conic
problem and the verification; the solvers; the synthesis; the command line on top; "the generic core
never imports hdd/; matplotlib lives only in report/"), adapted where the code grew past it: the design
pipeline and the design record sit above the synthesis, the plant sources (measured files, the benchmark)
above the pipeline, the report above the sources whose sections it draws, and the fleet, which designs,
checks and reports, above the report.
"""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"

# bottom to top; a module is in the layer of its longest prefix here ("frdsynth" alone: the package's face)
LAYERS = (
    ("ground", ("frdsynth", "frdsynth.errors", "frdsynth.frd", "frdsynth.controller", "frdsynth._threads",
                "frdsynth.formatting")),
    # a controller's periodic learning law is written in its JSON file: beside the files, below the rest of
    # frdsynth.periodic
    ("models and files", ("frdsynth.spec", "frdsynth.parametrization", "frdsynth.analysis", "frdsynth.step_response",
                          "frdsynth.io", "frdsynth.export", "frdsynth.identify", "frdsynth.periodic.law")),
    ("closed-loop maps", ("frdsynth.maps",)),
    ("conic problem and checks", ("frdsynth.problem", "frdsynth.verify", "frdsynth.periodic")),
    ("solvers and starts", ("frdsynth.solvers", "frdsynth.start", "frdsynth.refinement")),
    ("synthesis", ("frdsynth.synthesis",)),
    ("pipeline", ("frdsynth.pipeline",)),
    # the contracts: a design's record and directory, the fleet's result tables (both read by the report)
    ("records", ("frdsynth.record", "frdsynth.fleet.results")),
    ("plant sources", ("frdsynth.workflow", "frdsynth.hdd")),
    ("report", ("frdsynth.report",)),
    ("fleet", ("frdsynth.fleet",)),
    ("command line", ("frdsynth.cli",)),
)


def _modules() -> dict[str, tuple[Path, bool]]:
    """Module name -> (file, is a package's __init__)."""
    out = {}
    for path in sorted((SRC / "frdsynth").rglob("*.py")):
        parts = list(path.relative_to(SRC).with_suffix("").parts)
        package = parts[-1] == "__init__"
        out[".".join(parts[:-1] if package else parts)] = (path, package)
    return out


def _imports(modules) -> dict[str, set[str]]:
    """Module -> the modules of the package it imports (``from . import x`` of a submodule: that module)."""
    edges = {}
    for name, (path, package) in modules.items():
        here = name if package else name.rsplit(".", 1)[0]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = here.split(".")[: len(here.split(".")) - node.level + 1] if node.level else []
                target = ".".join(base + ([node.module] if node.module else []))
                found.update(f"{target}.{a.name}" if f"{target}.{a.name}" in modules else target for a in node.names)
        edges[name] = {m for m in found if m in modules and m != name}
    return edges


def _layer(module: str) -> int:
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (module == p or (p != "frdsynth" and module.startswith(p + "."))) and (best is None or len(p) > best[1]):
                best = (i, len(p))
    assert best is not None, f"{module} is in no layer: add it to LAYERS"
    return best[0]


def _cycle(edges) -> list[str] | None:
    """One import cycle (its modules in order), or None."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(m):
        state[m] = 1
        path.append(m)
        for n in sorted(edges[m]):
            if state.get(n) == 1:
                return path[path.index(n):] + [n]
            if n not in state and (found := visit(n)):
                return found
        path.pop()
        state[m] = 2
        return None

    for m in sorted(edges):
        if m not in state and (found := visit(m)):
            return found
    return None


def test_the_walk_sees_the_imports():
    """The walk finds imports at module level, relative ones, those inside functions, and the cycle finder
    and the layer table say what they should of small cases."""
    edges = _imports(_modules())
    assert len(edges) > 100
    assert "frdsynth.synthesis" in edges["frdsynth.pipeline"]  # from .synthesis import ...
    assert "frdsynth.hdd.params" in edges["frdsynth.hdd.stability"]  # from . import params as P
    assert "frdsynth.hdd.stability" in edges["frdsynth.fleet.tasks"]  # inside eigenvalue_checks
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) is None
    assert _layer("frdsynth") == _layer("frdsynth.frd") < _layer("frdsynth.periodic.law") < _layer("frdsynth.periodic")
    assert _layer("frdsynth.fleet.results") < _layer("frdsynth.report.fleet") < _layer("frdsynth.fleet.workflow")


def test_no_import_cycle():
    cycle = _cycle(_imports(_modules()))
    assert cycle is None, " -> ".join(cycle)


def test_no_module_imports_a_higher_layer():
    edges = _imports(_modules())
    upward = [f"{a} ({LAYERS[_layer(a)][0]}) imports {b} ({LAYERS[_layer(b)][0]})"
              for a in sorted(edges) for b in sorted(edges[a]) if _layer(b) > _layer(a)]
    assert not upward, "\n".join(upward)


def test_matplotlib_only_in_the_report():
    outside = []
    for name, (path, _) in _modules().items():
        if name.startswith("frdsynth.report"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            outside += [name for n in names if n.split(".")[0] == "matplotlib"]
    assert not outside, outside
