"""Solver-neutral interface: settings, status, solution, and the backend registry."""

from __future__ import annotations

import enum
import importlib
from dataclasses import dataclass, field
from typing import Callable, Protocol

import numpy as np

from ..errors import ValidationError
from ..problem.cones import ConicProblem


class Status(enum.Enum):
    OPTIMAL = "optimal"
    ALMOST_OPTIMAL = "almost optimal"
    PRIMAL_INFEASIBLE = "primal infeasible"
    DUAL_INFEASIBLE = "dual infeasible (unbounded)"
    MAX_ITERATIONS = "iteration limit"
    NUMERICAL_ERROR = "numerical error"

    @property
    def ok(self) -> bool:
        """A usable primal solution."""
        return self in (Status.OPTIMAL, Status.ALMOST_OPTIMAL)

    @property
    def infeasible(self) -> bool:
        return self in (Status.PRIMAL_INFEASIBLE, Status.DUAL_INFEASIBLE)


@dataclass(frozen=True)
class SolverSettings:
    """One flat settings record, validated once.

    ``tol_gap`` / ``tol_feas``: relative duality-gap and feasibility tolerances; ``max_iter``: interior-point
    iteration limit; ``verbose``: per-iteration log through ``log``; ``log``: a callable taking one line.
    """

    tol_gap: float = 1e-8
    tol_feas: float = 1e-8
    max_iter: int = 200
    verbose: bool = False
    log: Callable[[str], None] | None = None

    def __post_init__(self) -> None:
        if not (0 < self.tol_gap < 1 and 0 < self.tol_feas < 1):
            raise ValidationError("solver tolerances must lie in (0, 1)")
        if self.max_iter < 1:
            raise ValidationError("max_iter must be at least 1")


@dataclass(frozen=True)
class Solution:
    """What a backend returns.

    ``theta``, ``gamma``: the primal point (NaN-free only when ``status.ok``). ``dual_soc``: per SOC block,
    the dual cone variables (K, d) when available (for a primal-infeasible status, the certificate), used
    for diagnostics. ``iterations``, ``solve_time_s``: interior-point iterations and wall time.
    """

    status: Status
    theta: np.ndarray
    gamma: np.ndarray
    objective: float
    iterations: int
    solve_time_s: float
    solver: str
    dual_soc: tuple[np.ndarray, ...] = ()
    dual_linear: tuple[np.ndarray, ...] = ()
    info: dict = field(default_factory=dict)


class Backend(Protocol):
    name: str

    def solve(self, problem: ConicProblem, settings: SolverSettings) -> Solution: ...


# name -> "module:attribute"; imported on first use so that availability costs nothing at import time.
_REGISTRY: dict[str, str] = {
    "clarabel": "frdsynth.solvers.clarabel_backend:ClarabelBackend",
    "ipm": "frdsynth.solvers.ipm:StructuredIPM",
}


def available_backends() -> list[str]:
    return list(_REGISTRY)


def get_backend(name: str) -> Backend:
    """The backend registered under ``name``; ``ValidationError`` for an unknown name."""
    try:
        target = _REGISTRY[name]
    except KeyError:
        raise ValidationError(
            f"unknown solver {name!r}; choose one of {', '.join(_REGISTRY)}"
        ) from None
    module, attr = target.split(":")
    return getattr(importlib.import_module(module), attr)()
