"""frdsynth: data-driven mixed H2/H-infinity controller synthesis from frequency response data."""

from .controller import Controller, ControllerPath
from .errors import (
    FrdsynthError,
    InfeasibleError,
    SolverError,
    UnstableError,
    ValidationError,
    VerificationError,
)
from .frd import FRD, Spectrum

__version__ = "0.1.0"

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
