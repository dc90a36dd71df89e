"""The scripts of ``examples/`` as modules, for the tests that rebuild an example's models."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def load_example(directory: str, script: str):
    """``examples/<directory>/<script>`` imported once (as ``<directory>_<stem>``)."""
    name = f"{directory}_{Path(script).stem}"
    if name not in sys.modules:  # dataclasses need their module registered while it executes
        spec = importlib.util.spec_from_file_location(name, EXAMPLES / directory / script)
        sys.modules[name] = importlib.util.module_from_spec(spec)
        keep, sys.dont_write_bytecode = sys.dont_write_bytecode, True  # no __pycache__ in examples/
        try:
            spec.loader.exec_module(sys.modules[name])
        finally:
            sys.dont_write_bytecode = keep
    return sys.modules[name]
