"""The benchmark's data in the report (:mod:`.hdd_sections`): the per-case numbers of the record's
``extensions.benchmark`` and a re-simulation of the controller, with traces, for the time-domain figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..hdd import CASES, Case, SimResult, is_stable, simulate
from ..hdd.design import EXTENSION_KEY
from ..hdd.params import TS_FAST
from . import reference as R
from .data import ReportInputs

Scores = dict[int, tuple[float, float]]  # case -> (3 sigma(y_c) in % Tp, max |y_cp| in nm)
SPECTRUM_SEGMENT = 2**16  # Welch segments of y_c: 15 Hz resolution at the fast rate
SPECTRUM_MAX_HZ = 1e5


@dataclass(frozen=True)
class CaseRow:
    """One case: closed-loop stability (DSA, VCM only), the record's time-domain scores and H2-predicted
    3 sigma of the sampled position (NaN where the record has none)."""

    case: Case
    stable_dsa: bool
    stable_vcm_only: bool
    three_sigma_pct: float
    max_abs_ycp_nm: float
    predicted_three_sigma_pct: float


@dataclass(frozen=True)
class LearningData:
    """RRO learning in the report: the record's block (``extensions.benchmark.rro_learning``, or None),
    the worst case of the re-simulation, its y_c spectrum without learning (the feedback alone), and the
    learned part of the built-in RRO (what the table should approach; the table never sees it)."""

    record: dict | None
    worst_case: int
    spectrum_without: tuple[np.ndarray, np.ndarray]
    three_sigma_without_pct: float
    reference: np.ndarray


@dataclass(frozen=True)
class BenchmarkData:
    """The benchmark's numbers: ``rows`` per case from the record (stability computed from the
    state-space models when the record has none); ``scored``: the record holds the time-domain scores
    (a design that failed verification is not scored); ``example``: the example controllers' scores and
    where they come from; ``sim``: the re-simulation of the DSA-stable cases with traces (None when none
    is stable); ``spectra``: per simulated case, the Welch amplitude spectral density of y_c
    (nm/sqrt(Hz), :data:`SPECTRUM_SEGMENT`-sample segments) up to :data:`SPECTRUM_MAX_HZ`, as
    (freq_hz, asd)."""

    rows: tuple[CaseRow, ...]
    scored: bool
    example: Scores
    example_source: str
    sim: SimResult | None
    spectra: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    learning: LearningData | None = None


    @property
    def sim_scores(self) -> Scores:
        return {} if self.sim is None else {r.case.number: (r.three_sigma_pct, r.max_abs_ycp_nm)
                                            for r in self.sim.cases}

    @property
    def scores(self) -> Scores:
        """The design's scores: the record's, or the re-simulation's when the record holds none."""
        if self.scored:
            return {r.case.number: (r.three_sigma_pct, r.max_abs_ycp_nm) for r in self.rows}
        return self.sim_scores


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def case_scores(block) -> Scores:
    """``{case: (three_sigma_pct, max_abs_ycp_nm)}`` of a record ``cases`` list (entries without a case
    number are ignored)."""
    return {c["case"]: (_num(c.get("three_sigma_pct")), _num(c.get("max_abs_ycp_nm")))
            for c in block or [] if isinstance(c, dict) and isinstance(c.get("case"), int)}


def _flags(ext: dict, key: str):
    v = ext.get(key)
    return tuple(bool(x) for x in v) if isinstance(v, list) and len(v) == len(CASES) else None


def compute_benchmark(inputs: ReportInputs) -> BenchmarkData:
    """The benchmark's numbers of the record and the re-simulation of ``inputs.controller``."""
    ext = inputs.record["extensions"][EXTENSION_KEY]
    K = inputs.controller
    dsa = _flags(ext, "stable_dsa") or tuple(is_stable(K, c) for c in CASES)
    vcm = _flags(ext, "stable_vcm_only") or tuple(is_stable(K, c, vcm_only=True) for c in CASES)
    scores = case_scores(ext.get("cases"))
    predicted = {}
    for a in ext.get("analysis") or []:
        if isinstance(a, dict) and isinstance(a.get("case"), int):
            p = a.get("predicted_three_sigma_pct")
            predicted[a["case"]] = _num(p.get("total")) if isinstance(p, dict) else math.nan
    nan2 = (math.nan, math.nan)
    rows = tuple(CaseRow(c, dsa[i], vcm[i], *scores.get(c.number, nan2), predicted.get(c.number, math.nan))
                 for i, c in enumerate(CASES))
    example = case_scores((ext.get("example") or {}).get("cases"))
    source = "the record"
    if not example:
        example = {i + 1: v for i, v in enumerate(zip(R.EXAMPLE_THREE_SIGMA_PCT, R.EXAMPLE_MAX_ABS_YCP_NM))}
        source = "SPEC §9"
    stable = [c.number for c, ok in zip(CASES, dsa) if ok]
    sim = simulate(K, cases=stable, keep_traces=True) if stable else None
    learning = None
    if sim is not None and K.rro_learning is not None:
        learning = _learning(ext.get("rro_learning"), K, sim)
    return BenchmarkData(rows, bool(scores), example, source, sim, _spectra(sim) if sim is not None else {},
                         learning)


def _learning(block, K, sim: SimResult) -> LearningData:
    from ..hdd.disturbances import builtin_rro

    worst = max(sim.cases, key=lambda r: r.three_sigma_pct)
    alone = simulate(K, cases=[worst.case], keep_traces=True, learning=False).cases[0]
    f, a = welch_asd(alone.y_c, TS_FAST, nperseg=SPECTRUM_SEGMENT)
    keep = f <= SPECTRUM_MAX_HZ
    law = K.rro_learning
    X = np.fft.fft(builtin_rro())
    mask = np.zeros(X.size, dtype=bool)
    mask[law.harmonics] = mask[X.size - law.harmonics] = True
    reference = np.fft.ifft(np.where(mask, X, 0)).real
    return LearningData(block if isinstance(block, dict) else None, worst.case.number,
                        (f[keep], a[keep] * 1e9), alone.three_sigma_pct, reference)


def welch_asd(x, dt: float, *, nperseg: int) -> tuple[np.ndarray, np.ndarray]:
    """The estimate of :func:`frdsynth.analysis.amplitude_spectral_density` (scipy's Welch defaults: periodic
    Hann window, half-overlapping segments, constant detrend, density scaling, mean), equal to rounding, in
    a little more than half the time: one FFT of all segments at once instead of scipy's loop over them. The
    constant detrend is applied after the FFT: FFT(w (x - m)) = FFT(w x) - m FFT(w)."""
    from scipy import signal

    x = np.asarray(x, dtype=float)
    n = min(int(nperseg), x.size)
    step = n - n // 2
    segments = np.lib.stride_tricks.sliding_window_view(x, n)[::step][:(x.size - n) // step + 1]
    w = signal.get_window("hann", n)
    X = np.fft.rfft(segments * w, axis=-1)
    X -= segments.mean(axis=1)[:, None] * np.fft.rfft(w)
    pxx = (X.real**2 + X.imag**2).mean(axis=0) / ((w @ w) / dt)
    pxx[1:-1 if n % 2 == 0 else None] *= 2  # one-sided: all but DC (and Nyquist) twice
    return np.fft.rfftfreq(n, dt), np.sqrt(pxx)


def _spectra(sim: SimResult) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for r in sim.cases:
        f, a = welch_asd(r.y_c, TS_FAST, nperseg=SPECTRUM_SEGMENT)  # in m: scaled after
        keep = f <= SPECTRUM_MAX_HZ
        out[r.case.number] = (f[keep], a[keep] * 1e9)
    return out
