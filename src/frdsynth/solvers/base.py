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
class SolverInfo:
    """What a backend reports about its solve besides the solution, the same record for every backend;
    None where a backend has no value.

    ``primal_residual``, ``dual_residual``, ``relative_gap``: the final relative residuals and duality
    gap, in the scaled problem the tolerances apply to. ``native_status``: the solver's own status, when
    it has one besides ``Status``. ``setup_time_s``: the part of ``Solution.solve_time_s`` before the first
    iteration (s). ``rows``, ``cols``: the size of the constraint matrix solved. ``peak_rss_mb``: the
    process's peak resident memory after the solve (MiB). ``extra``: backend-specific figures, by name.
    """

    primal_residual: float | None = None
    dual_residual: float | None = None
    relative_gap: float | None = None
    native_status: str | None = None
    setup_time_s: float | None = None
    rows: int | None = None
    cols: int | None = None
    peak_rss_mb: float | None = None
    extra: dict = field(default_factory=dict)

    def residuals(self) -> dict[str, float]:
        """The available ones of ``primal_residual``, ``dual_residual``, ``relative_gap``, by name."""
        named = (("primal_residual", self.primal_residual), ("dual_residual", self.dual_residual),
                 ("relative_gap", self.relative_gap))
        return {k: float(v) for k, v in named if v is not None}


def process_peak_rss_mb() -> float:
    """The process's peak resident memory so far (MiB; Linux reports ru_maxrss in KiB)."""
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


@dataclass(frozen=True)
class Solution:
    """What a backend returns.

    ``theta``, ``gamma``: the primal point (NaN-free only when ``status.ok``). ``dual_soc``: per SOC block,
    the dual cone variables (K, d) when available (for a primal-infeasible status, the certificate), used
    for diagnostics. ``iterations``, ``solve_time_s``: interior-point iterations and wall time. ``info``:
    residuals, sizes and timings (``SolverInfo``).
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
    info: SolverInfo = field(default_factory=SolverInfo)


class Backend(Protocol):
    """``solve(problem, settings, start=theta)``: ``start`` is a point of the problem's theta (e.g. the
    previous solution of a nearly identical problem) the backend may start from; a backend without warm
    starts ignores it."""

    name: str

    def solve(self, problem: ConicProblem, settings: SolverSettings, *, start: np.ndarray | None = None) -> Solution: ...


# name -> "module:attribute"; imported on first use so that availability costs nothing at import time.
_REGISTRY: dict[str, str] = {
    "clarabel": "frdsynth.solvers.clarabel_backend:ClarabelBackend",
    "ipm": "frdsynth.solvers.ipm:StructuredIPM",
}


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
