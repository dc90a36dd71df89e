"""Exact multi-rate closed-loop simulation of the benchmark (SPEC sections 1, 7, 8) and its score.

By superposition, y_c = y_c^u + y^{df} + d_p: the open-loop fast-rate responses to d_f (through the VCM,
one per VCM plant) and d_p are computed once; the closed loop at TS is driven by
r[k] = d_RRO[k mod 420] - y^{df}(k TS) - d_p(k TS) and yields y_c^u and y_cp at all 20 fast instants of
each period directly (:mod:`.stability`, :mod:`.lti`). Conventions (checked against SPEC section 9):
zero initial state, fast samples n = 0 .. N_FAST-1, RRO index k mod 420 at slow step k, the scoring
window n = 100800 .. 1108799 (1,008,000 samples, 120 revolutions), ``std`` with ddof = 1 (MATLAB).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ..controller import Controller
from ..errors import UnstableError, ValidationError
from ..periodic.law import LiftedLoop, run_table
from . import params as P
from .disturbances import builtin_rro, check_rro, df_filter_ss, df_noise, dp_signal
from .._threads import blas_threads
from .lti import simulate_blocked
from .params import TEMPERATURES
from .plants import CASES, Case, ModalPlant, PlantUnit, resolve_cases
from .stability import slow_closed_loop

# the simulation's threads (the 2-core machine: 2.9 s for the 9 cases with one, see simulate)
SIM_THREADS = 2
WINDOW = slice(P.N_SKIP_FAST, P.N_SKIP_FAST + P.N_WINDOW_FAST)
DDOF = 1


@dataclass(frozen=True)
class CaseResult:
    """Score of one case.

    ``three_sigma_pct``: 3 std(y_c) / Tp * 100 over the window (fast rate); ``max_abs_ycp_nm``: max |y_cp|
    in nm over the window; ``three_sigma_yd_nm``: 3 std of the sampled y_d = y_c(k TS) in the window, nm.
    ``y_c``, ``y_cp`` (1,008,000,) in m when traces were kept, else None; the window starts at 0.1 s.
    ``table`` (revolutions, 420) in m: the RRO-learning table in use during each revolution (learning
    running and traces kept), else None; ``learning_radius``: the spectral radius of the exact
    per-revolution map of loop state and table (learning running), else None.
    """

    case: Case
    three_sigma_pct: float
    max_abs_ycp_nm: float
    three_sigma_yd_nm: float
    y_c: np.ndarray | None = None
    y_cp: np.ndarray | None = None
    table: np.ndarray | None = None
    learning_radius: float | None = None


@dataclass(frozen=True)
class SimResult:
    """Per-case results and the benchmark's worst-case values; ``rro_source`` "builtin" or "array"."""

    cases: tuple[CaseResult, ...]
    rro_source: str = "builtin"

    @property
    def worst_three_sigma_pct(self) -> float:
        return float(np.max([c.three_sigma_pct for c in self.cases]))  # a NaN case makes the worst NaN

    @property
    def worst_max_abs_ycp_nm(self) -> float:
        return float(np.max([c.max_abs_ycp_nm for c in self.cases]))

    @property
    def time_window(self) -> np.ndarray:
        """Times (s) of the kept fast samples."""
        return (np.arange(P.N_WINDOW_FAST) + P.N_SKIP_FAST) * P.TS_FAST


def vcm_df_response(case: PlantUnit | str) -> np.ndarray:
    """Open-loop VCM output (m) to d_f at the fast rate, n = 0..N_FAST-1, through the VCM plant of
    ``case`` (a Case, a fleet drive, or a temperature "LT"|"RT"|"HT": the benchmark's VCM there).

    Cached per VCM plant (the 9 cases have 3), a few at a time: each is 8.9 MB.
    """
    if isinstance(case, str):
        if case not in TEMPERATURES:
            raise ValidationError(f"unknown temperature {case!r} (LT, RT or HT)")
        case = next(c for c in CASES if c.temperature == case)
    return _vcm_df_response(*_vcm_key(case))


def _vcm_key(case: PlantUnit) -> tuple[bytes, bytes, bytes]:
    """The VCM plant of ``case`` as a hashable key (its modes' float64 bytes)."""
    p = case.vcm_plant()
    return p.w.tobytes(), p.zeta.tobytes(), p.b.tobytes()


@lru_cache(maxsize=6)
def _vcm_df_response(w: bytes, zeta: bytes, b: bytes) -> np.ndarray:
    """:func:`vcm_df_response` of the VCM plant with these modes (float64 bytes: a hashable key)."""
    Af, Bf, Cf = df_filter_ss()
    plant = ModalPlant(np.frombuffer(w), np.frombuffer(zeta), np.frombuffer(b))
    Av, Bv, Cv = plant.c2d(P.TS_FAST)
    nf, nv = Af.shape[0], Av.shape[0]
    A = np.zeros((nf + nv, nf + nv))
    A[:nf, :nf] = Af
    A[nf:, :nf] = Bv @ Cf
    A[nf:, nf:] = Av
    B = np.vstack([Bf, np.zeros((nv, 1))])
    C = np.hstack([np.zeros((1, nf)), Cv])
    y = simulate_blocked(A, B, C, np.zeros((1, 1)), df_noise()[:, None], block=64)[:, 0]
    y.setflags(write=False)
    return y


def simulate(controller: Controller, *, cases=None, rro=None, keep_traces: bool = False,
             learning: bool = True) -> SimResult:
    """Simulate the benchmark's 1.1 s closed loop for each case and score it.

    Parameters
    ----------
    controller : Controller
        Two channels (vcm, pzt) at Ts = TS.
    cases : iterable of int, Case or fleet drives, optional
        Default all 9.
    rro : (420,) array in m, optional
        One revolution of RRO (e.g. :func:`load_rro`); default :func:`builtin_rro`.
    keep_traces : bool
        Keep y_c, y_cp over the window (and the learning table per revolution) in the results.
    learning : bool
        Run the controller's RRO learning law (``controller.rro_learning``, :mod:`frdsynth.periodic.law`)
        when it has one; ``False`` simulates the feedback alone.

    Raises
    ------
    UnstableError
        When a case's slow-rate closed loop has an eigenvalue on or outside the unit circle, or, with RRO
        learning, when the table diverges (the exact per-revolution map's spectral radius is not below 1).
    """
    # the run is many products of a few dozen rows and a short recursion: BLAS threads only contend
    # (the 9 cases took 5.4-6.5 s with them, 1.5-2.2 s without, on the 2-core machine while busy)
    with blas_threads():
        return _simulate(controller, cases, rro, keep_traces, learning)


def _simulate(controller: Controller, cases, rro, keep_traces: bool, learning: bool) -> SimResult:
    cs = resolve_cases(cases)
    source = "builtin" if rro is None else "array"
    rro = builtin_rro() if rro is None else check_rro(rro)
    law = getattr(controller, "rro_learning", None) if learning else None
    if law is not None and law.period != P.SECTORS:
        raise ValidationError(f"the controller's rro_learning period is {law.period}; the benchmark's is {P.SECTORS}")
    # two threads (numpy's products release the GIL, each runs on one BLAS thread): the open-loop responses
    # to d_p and d_f (one per VCM plant) while the closed loops are checked, then the cases
    with ThreadPoolExecutor(max_workers=SIM_THREADS) as pool:
        dp_f = pool.submit(dp_signal)
        keys = [_vcm_key(c) for c in cs]
        vcms = {key: pool.submit(_vcm_df_response, *key) for key in dict.fromkeys(keys)}
        loops = []
        for c in cs:
            loop = slow_closed_loop(controller, c)
            rad = loop.pole_radius()
            if not rad < 1.0:
                raise UnstableError(
                    f"the closed loop of {c.name} is unstable (largest pole radius {rad:.6g})"
                )
            loops.append(loop)
        dp = dp_f.result()
        runs = [pool.submit(_case, c, loop, vcms[key].result(), dp, rro, law, keep_traces)
                for c, loop, key in zip(cs, loops, keys)]
        out = [r.result() for r in runs]
    return SimResult(tuple(out), source)


def _case(c, loop, ydf, dp, rro, law, keep_traces: bool) -> CaseResult:
    """One case's run and score (:func:`simulate`)."""
    table = radius = None
    if law is not None:
        lifted = _lifted(loop, law)
        radius = lifted.convergence_radius(law)
        if not radius < 1.0:
            raise UnstableError(f"the RRO-learning table diverges in the closed loop of {c.name} (spectral radius "
                                f"{radius:.6g} of the per-revolution map of loop state and table)")
        table = run_table(lifted, law, _slow_input(rro, ydf, dp))
    yc, ycp = closed_loop_traces(loop, rro, ydf, dp, table=table)
    yc, ycp = yc[WINDOW], ycp[WINDOW]
    yd = yc[:: P.MR_P]
    return CaseResult(
        case=c,
        three_sigma_pct=float(3 * np.std(yc, ddof=DDOF) / P.TRACK_PITCH * 100),
        max_abs_ycp_nm=float(np.max(np.abs(ycp)) * 1e9),
        three_sigma_yd_nm=float(3 * np.std(yd, ddof=DDOF) * 1e9),
        y_c=yc if keep_traces else None,
        y_cp=ycp if keep_traces else None,
        table=table[: table.size // P.SECTORS * P.SECTORS].reshape(-1, P.SECTORS)
        if keep_traces and table is not None else None,
        learning_radius=radius,
    )


def _slow_input(rro, ydf, dp) -> np.ndarray:
    """r[k] = d_RRO[k mod 420] - y^{df}(k TS) - d_p(k TS): the loop's input at the sampling instants."""
    n_slow = (dp.size - 1) // P.MR_P + 1
    k = np.arange(n_slow)
    return rro[k % P.SECTORS] - ydf[k * P.MR_P] - dp[k * P.MR_P]


def learning_table(loop, law, rro, ydf, dp) -> np.ndarray:
    """The RRO-learning table c[k mod 420] in use at every slow step k (m), the law of
    :mod:`frdsynth.periodic.law` running in the closed loop ``loop`` from t = 0: the controller's input is
    e'(k) = r(k) - c[k mod 420] - y_c^u(k TS), and the table sees nothing else."""
    return run_table(_lifted(loop, law), law, _slow_input(rro, ydf, dp))


def _lifted(loop, law) -> LiftedLoop:
    """One revolution of ``loop`` from r' to e' = r' - y_c^u(k TS) (:class:`frdsynth.periodic.law.LiftedLoop`)."""
    return LiftedLoop.build(loop.A, loop.B, loop.C_yc[0], loop.D_yc[0], law.period)


def closed_loop_traces(loop, rro, ydf, dp, *, table=None) -> tuple[np.ndarray, np.ndarray]:
    """y_c and y_cp (m) at every fast step n = 0..len(dp)-1 of the closed loop ``loop``
    (:class:`SlowClosedLoop`), given the open-loop VCM response to d_f ``ydf`` and d_p ``dp`` (m, same
    length), one revolution of RRO ``rro`` (m) and, with RRO learning, the table subtracted from the
    error at every slow step (:func:`learning_table`)."""
    n_fast = dp.size
    r = _slow_input(rro, ydf, dp)
    if table is not None:
        r = r - table
    C = np.vstack([loop.C_yc, loop.C_ycp])
    D = np.vstack([loop.D_yc, loop.D_ycp])
    Y = simulate_blocked(loop.A, loop.B, C, D, r[:, None], block=48)
    yc = Y[:, : P.MR_P].ravel()[:n_fast] + ydf + dp
    ycp = Y[:, P.MR_P:].ravel()[:n_fast]
    return yc, ycp


def result_to_json(sim: SimResult) -> dict:
    """The ``{"cases": [...], "worst": {...}}`` dictionary written by ``hdd simulate --json``."""
    return {
        "cases": [
            {
                "case": r.case.number if isinstance(r.case, Case) else r.case.name,
                "temperature": r.case.temperature,
                "pzt_gain": r.case.pzt_gain,
                "three_sigma_pct": r.three_sigma_pct,
                "max_abs_ycp_nm": r.max_abs_ycp_nm,
            }
            for r in sim.cases
        ],
        "worst": {
            "three_sigma_pct": sim.worst_three_sigma_pct,
            "max_abs_ycp_nm": sim.worst_max_abs_ycp_nm,
        },
    }
