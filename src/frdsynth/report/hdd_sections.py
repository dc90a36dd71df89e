"""The benchmark's part of the design report (:data:`EXTENSION`, registered in :mod:`.extensions` for the
record's ``extensions.benchmark``): its scores against the references, the per-case table, the time
traces and the spectrum of the re-simulation, and the benchmark model that rebuilds the plants. The
numbers are the record's; the traces come from the re-simulation of :mod:`.hdd_data`."""

from __future__ import annotations

import math
from html import escape

import numpy as np

from ..hdd.design import EXTENSION_KEY, recorded_plants
from ..hdd.params import PZT_STROKE_LIMIT_NM, TRACK_PITCH, TS_FAST
from . import figures as F
from . import hdd_figures as H
from . import reference as R
from .data import Extension, ReportData
from .hdd_data import SPECTRUM_MAX_HZ, BenchmarkData, Scores, compute_benchmark
from .layout import TRACE_BINS
from .markup import fmt, img, table, worst

TRACE_SECONDS = 2 / 120  # two revolutions of the disk


def _stable(ok: bool) -> str:
    return '<span class="passed">stable</span>' if ok else '<span class="failed">UNSTABLE</span>'


def _references(b: BenchmarkData) -> dict[str, Scores]:
    """label -> scores for the design, the example controllers and the paper."""
    paper = {i + 1: v for i, v in enumerate(zip(R.PAPER_THREE_SIGMA_PCT, R.PAPER_MAX_ABS_YCP_NM))}
    design = "this design" + ("" if b.scored else " (re-simulated: the record holds no scores)")
    return {design: b.scores, f"example controllers ({b.example_source})": b.example,
            "paper (12th order, MOSEK)": paper}


def summary(data: ReportData) -> tuple[str, str, str]:
    """The section after the report's summary: banners (unstable cases, stroke limit, re-simulation
    disagreeing with the record) and the worst scores of the design and the references."""
    b = data.extras[EXTENSION_KEY]
    out = []
    unstable = [r.case.number for r in b.rows if not r.stable_dsa]
    if unstable:
        out.append(f'<div class="banner bad">UNSTABLE dual-stage loop in case(s) '
                   f'{", ".join(map(str, unstable))}: not simulated.</div>')
    over = [n for n, v in b.scores.items() if v[1] >= PZT_STROKE_LIMIT_NM]
    if over:
        out.append(f'<div class="banner bad">PZT stroke limit {PZT_STROKE_LIMIT_NM:g} nm exceeded in '
                   f'case(s) {", ".join(map(str, over))}.</div>')
    rows = [[escape(label), fmt(worst([v[0] for v in s.values()])), fmt(worst([v[1] for v in s.values()])),
             str(len(s))] for label, s in _references(b).items()]
    out.append(table(["controller", "worst 3σ(y_c) [% Tp]", "worst max |y_cp| [nm]", "cases"], rows))
    out.append(_consistency(b))
    return "benchmark-summary", "Benchmark scores", "".join(out)


def _consistency(b: BenchmarkData) -> str:
    """Whether the re-simulation of the controller reproduces the record's per-case scores."""
    if not b.scored:
        return "<p class=meta>The record holds no time-domain scores (the design is not verified); the scores " \
               "shown are the re-simulation's.</p>"
    bad = []
    sim = b.sim_scores
    for n, (sig, ycp) in b.scores.items():
        if n not in sim:
            continue
        ds, dy = sim[n]
        if not (math.isclose(sig, ds, rel_tol=1e-3, abs_tol=1e-3) and math.isclose(ycp, dy, rel_tol=1e-3, abs_tol=1e-3)):
            bad.append(f"case {n}: record {fmt(sig, '.3f')} % / {fmt(ycp, '.3f')} nm, "
                       f"re-simulated {fmt(ds, '.3f')} % / {fmt(dy, '.3f')} nm")
    if bad:
        more = f"; and {len(bad) - 3} more case(s)" if len(bad) > 3 else ""
        return ('<div class="banner warn">The record disagrees with the re-simulation of the controller: '
                f'{escape("; ".join(bad[:3]) + more)}</div>')
    return "<p class=meta>The re-simulation of the controller reproduces the record's per-case scores.</p>"


def sections(data: ReportData, *, dpi: int) -> list[tuple[str, str, str]]:
    """(id, title, html) of the benchmark's sections."""
    b = data.extras[EXTENSION_KEY]
    out = [("cases", "Per-case results (benchmark)", _case_table(b)),
           ("scores", "Scores against the references", _scores(b, dpi=dpi)),
           ("time", "Time traces", _traces(b, dpi=dpi)),
           ("spectrum", "Amplitude spectrum of y_c", _spectrum(b, dpi=dpi))]
    if b.learning is not None:
        out.append(("rro-learning", "RRO learning", _learning(b, dpi=dpi)))
    return out


def _learning(b: BenchmarkData, *, dpi: int) -> str:
    """The law's figures from the record, the table converging and y_c's spectrum with and without it."""
    ld = b.learning
    out = []
    rec = ld.record or {}
    if rec:
        pred = rec.get("predicted_three_sigma_pct") or {}
        simd = rec.get("simulated_three_sigma_pct") or {}
        fac = rec.get("max_factor_per_case") or {}
        rad = rec.get("lifted_radius_per_case") or {}

        def col(d, key, i):
            v = d.get(key)
            return fmt(v[i], ".4g") if isinstance(v, list) and i < len(v) and v[i] is not None else "–"

        simyd = rec.get("simulated_three_sigma_yd_pct") or {}
        rows = [[str(i + 1), col(fac, "dsa", i), col(rad, "dsa", i), col(fac, "vcm_only", i), col(rad, "vcm_only", i),
                 col(pred, "without", i), col(pred, "with", i), col(simyd, "without", i), col(simyd, "with", i),
                 col(simd, "without", i), col(simd, "with", i)]
                for i in range(len(b.rows))]
        out.append(f"<p>{rec.get('harmonics_learned', '?')} of {rec.get('harmonics_candidates', '?')} harmonics of "
                   f"120 Hz learned; convergence required on every case with both actuators and with the PZT failed "
                   f"(factor per revolution at most {fmt(rec.get('rho_max'), 'g')}).</p>")
        out.append(table(["case", "factor DSA", "lifted radius DSA", "factor VCM only", "lifted radius VCM only",
                          "predicted 3σ(y_d) without", "with", "simulated 3σ(y_d) without", "with",
                          "simulated 3σ(y_c) without", "with"], rows))
        out.append("<p class=meta>Factor: the largest |1 − g S(ω_h)| over the learned harmonics on the model's "
                   "exact FRD; lifted radius: the spectral radius of the exact per-revolution map of loop state and "
                   "table (below 1: the table converges). 3σ in % Tp: the prediction (design spectra, the learning's "
                   "noise model) is of the sampled position y_d, the score of y_c at the fast rate.</p>")
    upd = {}
    for r in b.sim.cases:
        if r.table is not None:
            d = np.diff(np.vstack([np.zeros(r.table.shape[1]), r.table]), axis=0)
            upd[f"case {r.case.number}"] = np.sqrt((d ** 2).mean(axis=1)) * 1e9
    worst_r = next(r for r in b.sim.cases if r.case.number == ld.worst_case)
    if worst_r.table is not None:
        revs = np.arange(worst_r.table.shape[0])
        fig = H.fig_learning(revs, upd, worst_r.table[-1] * 1e9, ld.reference * 1e9,
                             title="RMS of the table's update per revolution")
        out.append(img(fig, "learning table", "Top: how much the table changes in each revolution (all simulated "
                       "cases; it falls as the table converges, down to the random error it keeps absorbing). "
                       f"Bottom: case {ld.worst_case}'s table in use during the last revolution against the built-in RRO at "
                       "the learned harmonics (the table never sees the RRO: it learns from the error).", dpi=dpi))
    spectra = {f"case {ld.worst_case} without learning ({fmt(ld.three_sigma_without_pct, '.2f')} %)": ld.spectrum_without,
               f"case {ld.worst_case} with learning ({fmt(worst_r.three_sigma_pct, '.2f')} %)": b.spectra[ld.worst_case]}
    fig = F.fig_spectra(None, spectra, title=f"y_c of case {ld.worst_case} with and without RRO learning",
                        xlim=(10, SPECTRUM_MAX_HZ))
    out.append(img(fig, "learning spectrum", "Welch estimate of y_c over the scoring window of the worst case, the "
                   "feedback alone and with the learning table running: the lines at multiples of 120 Hz fall where "
                   "harmonics are learned.", dpi=dpi))
    return "".join(out)


def _case_table(b: BenchmarkData) -> str:
    scores = b.scores
    nan2 = (math.nan, math.nan)
    rows = [[str(r.case.number), r.case.temperature, fmt(r.case.pzt_gain, "g"), fmt(scores.get(r.case.number, nan2)[0]),
             fmt(scores.get(r.case.number, nan2)[1]), fmt(r.predicted_three_sigma_pct), _stable(r.stable_dsa),
             _stable(r.stable_vcm_only)] for r in b.rows]
    rows.append(["worst", "", "", fmt(worst([v[0] for v in scores.values()])),
                 fmt(worst([v[1] for v in scores.values()])), fmt(worst([r.predicted_three_sigma_pct for r in b.rows])),
                 _stable(all(r.stable_dsa for r in b.rows)), _stable(all(r.stable_vcm_only for r in b.rows))])
    head = ["case", "temp.", "PZT gain", "3σ(y_c) [% Tp]", "max |y_cp| [nm]", "H2-predicted 3σ(y_d) [% Tp]",
            "DSA", "VCM only"]
    source = "the record" if b.scored else "the re-simulation here (the record holds none)"
    note = (f"<p class=meta>3σ(y_c) and max |y_cp|: from {source}, the exact multi-rate simulation over the "
            "benchmark's 1.0 s scoring window (built-in RRO); H2 prediction of the sampled position and "
            "stability (state-space eigenvalues, dual stage and VCM only) from the record. The margins per "
            "case are in Loop margins.</p>")
    return table(head, rows, left=2, classes=[None] * len(b.rows) + ["worst"]) + note


def _scores(b: BenchmarkData, *, dpi: int) -> str:
    refs = _references(b)
    cases = [r.case.number for r in b.rows]
    missing = (math.nan, math.nan)
    series = {label: tuple([s.get(n, missing)[q] for n in cases] for q in (0, 1)) for label, s in refs.items()}
    fig = H.fig_score_comparison(cases, series, stroke_limit_nm=PZT_STROKE_LIMIT_NM,
                                 title="max |y_cp| and 3σ(y_c) per case")
    head = ["case"] + [f"{escape(lbl)} {q}" for lbl in refs for q in ("3σ [%]", "|y_cp| [nm]")]
    rows = [[str(n)] + [fmt(v) for lbl in refs for v in refs[lbl].get(n, missing)] for n in cases]
    return (img(fig, "per-case scores", "Per-case max |y_cp| (left, PZT stroke limit dashed red) and 3σ(y_c) "
                "(right) for this design, the benchmark's example controllers and the seed paper (its last "
                f"figure; its text quotes a worst 3σ of {R.PAPER_WORST_THREE_SIGMA_PCT_TEXT:g} %).", dpi=dpi)
            + table(head, rows))


def _traces(b: BenchmarkData, *, dpi: int) -> str:
    if b.sim is None:
        return "<p>No stable case to simulate.</p>"
    n = round(TRACE_SECONDS / TS_FAST)
    t_window = b.sim.time_window  # 10^6 times: made once
    t = t_window[:n]  # every fast sample: the figure draws the extremes of each pixel column
    ycp = {f"case {r.case.number}": r.y_cp[:n] * 1e9 for r in b.sim.cases}
    yc = {f"case {r.case.number}": r.y_c[:n] * 1e9 for r in b.sim.cases}
    fig = H.fig_position_traces(t, ycp, yc, stroke_limit_nm=PZT_STROKE_LIMIT_NM, track_pitch_nm=TRACK_PITCH * 1e9,
                                title="PZT output y_cp (top) and head position y_c (bottom)")
    raw = img(fig, "time traces", f"Raw y_cp and y_c of all simulated cases over the first {TRACE_SECONDS * 1e3:.1f} "
              f"ms (two revolutions) of the scoring window, each line through the smallest and largest of its 1 µs "
              f"samples in each of {TRACE_BINS} time bins (about one per pixel: what a line through all of them "
              f"shows); dashed red: the ±{PZT_STROKE_LIMIT_NM:g} nm PZT stroke.", dpi=dpi)
    by_label = {f"case {r.case.number}": r for r in b.sim.cases}
    fig = H.fig_case_envelopes(
        t_window, {k: r.y_cp for k, r in by_label.items()}, {k: r.y_c for k, r in by_label.items()},
        scale=1e9, stroke_limit_nm=PZT_STROKE_LIMIT_NM,
        subtitles={k: (f"{k} ({r.case.temperature}, PZT ×{r.case.pzt_gain:g})\n"
                       f"3σ {r.three_sigma_pct:.2f} %, max |y_cp| {r.max_abs_ycp_nm:.1f} nm")
                   for k, r in by_label.items()},
        title="y_c and y_cp over the whole scoring window, per case")
    env = img(fig, "per-case envelopes", "Per case, the band between the minimum and the maximum of y_c (blue) and "
              "y_cp (orange) over bins of 1/600 of the 1.0 s scoring window: the whole trace at screen resolution.",
              dpi=dpi)
    return raw + env


def _spectrum(b: BenchmarkData, *, dpi: int) -> str:
    if b.sim is None:
        return "<p>No stable case to simulate.</p>"
    spectra = {f"case {n}": fa for n, fa in b.spectra.items()}
    fig = F.fig_spectra(None, spectra, title="amplitude spectral density of y_c", xlim=(10, SPECTRUM_MAX_HZ))
    return img(fig, "y_c spectrum", "Welch estimate (2^16-sample segments, 15 Hz resolution) of y_c over the scoring "
               "window, per case; the RRO shows as lines at multiples of 120 Hz.", dpi=dpi)


EXTENSION = Extension(EXTENSION_KEY, sections, lead=summary, compute=compute_benchmark, model=recorded_plants)
