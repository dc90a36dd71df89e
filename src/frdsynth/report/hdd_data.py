"""The benchmark part of the report (record source ``"hdd-benchmark"``): the per-case numbers of the record's
``extensions.benchmark`` and a re-simulation of the controller, with traces, for the time-domain figures."""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ValidationError
from ..hdd import CASES, Case, SimResult, is_stable, simulate
from ..record import METRICS_FILE
from . import reference as R
from .data import ReportInputs

Scores = dict[int, tuple[float, float]]  # case -> (3 sigma(y_c) in % Tp, max |y_cp| in nm)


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
class BenchmarkData:
    """The benchmark's numbers: ``rows`` per case from the record (stability computed from the
    state-space models when the record has none); ``scored``: the record holds the time-domain scores
    (a design that failed verification is not scored); ``example``: the example controllers' scores and
    where they come from; ``sim``: the re-simulation of the DSA-stable cases with traces (None when none
    is stable)."""

    rows: tuple[CaseRow, ...]
    scored: bool
    example: Scores
    example_source: str
    sim: SimResult | None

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
    ext = (inputs.record.get("extensions") or {}).get("benchmark")
    if ext is not None and not isinstance(ext, dict):
        raise ValidationError(f"{inputs.source_dir / METRICS_FILE}: 'extensions.benchmark' is not a JSON object")
    ext = ext or {}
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
    return BenchmarkData(rows, bool(scores), example, source, sim)
