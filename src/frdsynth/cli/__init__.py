"""The ``frdsynth`` command line: the group and what the commands share in :mod:`.app`, the commands in one
module each, which adds them to ``main`` (or its ``hdd`` group) as it is imported."""

from .app import main
from . import analyze_commands, design_commands, export_commands, hdd_commands, report_commands  # noqa: F401
from . import fleet_commands, identify_commands  # noqa: F401

__all__ = ["main"]
