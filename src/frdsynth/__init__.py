"""frdsynth: data-driven mixed H2/H-infinity controller synthesis from frequency response data.

The data types are imported on first use (module ``__getattr__``): ``import frdsynth`` and the command
line's ``--version`` and ``--help`` then load neither NumPy nor SciPy.
"""

from importlib import import_module

from .errors import (
    FrdsynthError,
    InfeasibleError,
    SolverError,
    UnstableError,
    ValidationError,
    VerificationError,
)

__version__ = "0.1.0"

# public name -> the module that defines it
_LAZY = {"FRD": ".frd", "Spectrum": ".frd", "Controller": ".controller", "ControllerPath": ".controller"}

__all__ = [
    "FRD",
    "Spectrum",
    "Controller",
    "ControllerPath",
    "FrdsynthError",
    "ValidationError",
    "InfeasibleError",
    "SolverError",
    "VerificationError",
    "UnstableError",
]


def __getattr__(name: str):
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value  # once: later look-ups do not come here
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
