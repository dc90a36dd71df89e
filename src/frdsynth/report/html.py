"""The self-contained HTML design report of a benchmark design directory.

``render_report(dir)`` reads ``dir/controller.json`` and ``dir/metrics.json`` (written by
``frdsynth hdd design``), recomputes the closed loops and the benchmark simulation of the controller
(:mod:`.data`), draws the figures (:mod:`.figures`, embedded as base64 PNG) and writes
``dir/report.html`` atomically. The page loads nothing from outside: inline CSS, no scripts.
"""

from __future__ import annotations

import base64
import io
import math
from datetime import datetime, timezone
from html import escape
from pathlib import Path as FsPath

import numpy as np

from .. import __version__
from ..analysis import amplitude_spectral_density
from ..hdd.params import PZT_STROKE_LIMIT_NM, TRACK_PITCH, TS_FAST
from ..io.files import atomic_write_text
from . import figures as F
from . import reference as R
from .data import ReportData, case_scores, compute, hinf_bounds, load_inputs

REPORT_FILE = "report.html"
TRACE_SECONDS = 2 / 120  # two revolutions of the disk
TRACE_STEP = 4  # plot every 4th fast sample: 1 us resolution is invisible at this width

_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0 auto;max-width:1180px;
padding:0 24px 48px;color:#1d232a;line-height:1.4}
h1{font-size:1.6em;margin:24px 0 4px}h2{font-size:1.25em;border-bottom:2px solid #d7dde3;
padding-bottom:3px;margin-top:34px}h3{font-size:1.05em;margin:18px 0 6px}
.meta{color:#56616d;font-size:.9em;margin:0 0 12px}
table{border-collapse:collapse;font-size:.86em;margin:8px 0 12px}
th,td{border:1px solid #ccd3da;padding:3px 8px;text-align:right}
th{background:#eef2f5}td.l,th.l{text-align:left}
tr.worst td{font-weight:bold;background:#f6f7f9}
.pass{color:#1a7f37;font-weight:bold}.fail{color:#fff;background:#cf222e;font-weight:bold;padding:0 6px;
border-radius:3px}
.banner{padding:10px 14px;border-radius:6px;font-weight:bold;font-size:1.05em;margin:10px 0}
.banner.ok{background:#dafbe1;border:1px solid #1a7f37;color:#116329}
.banner.bad{background:#ffebe9;border:2px solid #cf222e;color:#a40e26}
.banner.warn{background:#fff8c5;border:1px solid #bf8700;color:#6c4b00;font-weight:normal;font-size:.95em}
figure{margin:14px 0}figure img{max-width:100%;border:1px solid #e4e8ec}
figcaption{font-size:.85em;color:#56616d;margin-top:4px}
nav{font-size:.9em}nav a{margin-right:12px}
"""


def render_report(out_dir, *, n_freq: int = 2000, dpi: int = 100, now: datetime | None = None) -> FsPath:
    """Write ``out_dir/report.html`` for the design in ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : path
        Holds ``controller.json`` and ``metrics.json``; the report is written next to them.
    n_freq : int
        Points of the log frequency grid, 10 Hz .. 25.2 kHz, of the Bode plots.
    dpi : int
        Resolution of the embedded PNG figures.
    now : datetime, optional
        Time stamp printed in the report (default: the current UTC time).

    Raises
    ------
    ValidationError
        When a file is missing or malformed (the message names it).
    """
    data = compute(load_inputs(out_dir), n_freq=n_freq)
    page = _page(data, dpi=dpi, now=now or datetime.now(timezone.utc))
    path = FsPath(out_dir) / REPORT_FILE
    atomic_write_text(path, page)
    return path


# ---------------------------------------------------------------- formatting


def _f(x, spec: str = ".2f") -> str:
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
        return "—" if x is None else escape(str(x))
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    try:
        return format(x, spec)
    except ValueError:  # e.g. a float where an integer format was asked for
        return format(x, "g")


def _status(ok) -> str:
    if ok is None:
        return "—"
    return '<span class="pass">passed</span>' if ok else '<span class="fail">FAILED</span>'


def _yes(ok: bool) -> str:
    return '<span class="pass">stable</span>' if ok else '<span class="fail">UNSTABLE</span>'


def _table(head, rows, *, left=1, classes=None) -> str:
    """``head``: header cells; ``rows``: lists of HTML cells (already escaped); the first ``left``
    columns are left-aligned."""
    def cells(tag, values):
        return "".join(f'<{tag}{" class=l" if j < left else ""}>{v}</{tag}>' for j, v in enumerate(values))
    body = "".join(
        f'<tr{f" class={classes[i]}" if classes and classes[i] else ""}>{cells("td", r)}</tr>'
        for i, r in enumerate(rows)
    )
    return f"<table><thead><tr>{cells('th', head)}</tr></thead><tbody>{body}</tbody></table>"


def _img(fig, alt: str, caption: str, *, dpi: int) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    b64 = base64.b64encode(buf.getvalue()).decode("ascii")
    return (f'<figure><img alt="{escape(alt)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{caption}</figcaption></figure>")


# ---------------------------------------------------------------- sections


def _page(data: ReportData, *, dpi: int, now: datetime) -> str:
    m = data.inputs.metrics
    sections = [
        ("summary", "Summary", _summary(data)),
        ("verification", "Verification", _verification(m)),
        ("cases", "Per-case results", _case_table(data)),
        ("scores", "Scores against the references", _scores(data, dpi=dpi)),
        ("sensitivity", "Closed-loop sensitivity S", _closed_loop_fig(data, "S", dpi=dpi)),
        ("vcm-input", "Disturbance to VCM input U_vcm", _closed_loop_fig(data, "U", dpi=dpi)),
        ("open-loop", "Open loop L = G K", _open_loop(data, dpi=dpi)),
        ("time", "Time traces", _traces(data, dpi=dpi)),
        ("spectrum", "Amplitude spectrum of y_c", _spectrum(data, dpi=dpi)),
        ("design", "Design settings and iterations", _design(m, dpi=dpi)),
    ]
    nav = "".join(f'<a href="#{sid}">{escape(title)}</a>' for sid, title, _ in sections)
    body = "".join(f'<section id="{sid}"><h2>{escape(title)}</h2>{html}</section>'
                   for sid, title, html in sections)
    K = data.inputs.controller
    meta = (f"generated {now.strftime('%Y-%m-%d %H:%M UTC')} by frdsynth {escape(__version__)} · "
            f"design directory <code>{escape(str(data.inputs.source_dir))}</code> · controller order "
            f"{K.order}, channels {escape(', '.join(K.channel_names))}, Ts {K.Ts * 1e6:.3f} µs")
    return ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
            "<title>frdsynth design report: IEEJ dual-stage HDD benchmark</title>"
            f"<style>{_CSS}</style></head><body>"
            "<h1>frdsynth design report: IEEJ dual-stage HDD benchmark</h1>"
            f'<p class=meta>{meta}</p><nav>{nav}</nav>{body}</body></html>\n')


def _worst(values, pick=max):
    """``pick`` (max or min) of the values that are not NaN; NaN when none is."""
    vals = [v for v in values if not math.isnan(v)]
    return pick(vals) if vals else math.nan


def _reference_scores(data: ReportData) -> dict:
    """label -> {case: (three_sigma_pct, max_abs_ycp_nm)} for the design, the example and the paper."""
    design = {n: (r.three_sigma_pct, r.max_abs_ycp_nm) for n, r in data.sim_by_case.items()}
    example = case_scores((data.inputs.metrics.get("example") or {}).get("cases"))
    example_src = "metrics.json"
    if not example:
        example = {i + 1: v for i, v in enumerate(zip(R.EXAMPLE_THREE_SIGMA_PCT, R.EXAMPLE_MAX_ABS_YCP_NM))}
        example_src = "SPEC §9"
    paper = {i + 1: v for i, v in enumerate(zip(R.PAPER_THREE_SIGMA_PCT, R.PAPER_MAX_ABS_YCP_NM))}
    return {"this design": design, f"example controllers ({example_src})": example,
            "paper (12th order, MOSEK)": paper}


def _summary(data: ReportData) -> str:
    m = data.inputs.metrics
    refs = _reference_scores(data)
    rows = []
    for label, scores in refs.items():
        sig = _worst([v[0] for v in scores.values()])
        ycp = _worst([v[1] for v in scores.values()])
        rows.append([escape(label), _f(sig), _f(ycp), str(len(scores))])
    out = []
    unstable = [a.case.number for a in data.analysis if not a.stable_dsa]
    design = refs["this design"]
    if unstable:
        out.append(f'<div class="banner bad">UNSTABLE dual-stage loop in case(s) '
                   f'{", ".join(map(str, unstable))}: not simulated.</div>')
    over = [n for n, v in design.items() if v[1] >= PZT_STROKE_LIMIT_NM]
    if over:
        out.append(f'<div class="banner bad">PZT stroke limit {PZT_STROKE_LIMIT_NM:g} nm exceeded in '
                   f'case(s) {", ".join(map(str, over))}.</div>')
    if data.inputs.unverified:
        out.append(f'<div class="banner bad">UNVERIFIED controller: this report shows '
                   f'{escape(data.inputs.controller_file)}, a design that failed verification.</div>')
    ver = m.get("verification")
    if isinstance(ver, dict) and "passed" in ver:
        out.append('<div class="banner ok">Verification passed.</div>' if ver["passed"] else
                   '<div class="banner bad">Verification FAILED (see below).</div>')
    out.append(_table(["controller", "worst 3σ(y_c) [% Tp]", "worst max |y_cp| [nm]", "cases"], rows))
    out.append(_consistency(m, design))
    settings = m.get("settings") if isinstance(m.get("settings"), dict) else {}
    facts = [f"{k} {escape(str(settings[k]))}" for k in ("preset", "order", "points", "iterations", "solver")
             if k in settings]
    timing = m.get("timing_s") if isinstance(m.get("timing_s"), dict) else {}
    for key, what in (("synthesis", "synthesis"), ("total", "total")):
        if isinstance(timing.get(key), (int, float)):
            facts.append(f"{what} time {_f(timing[key], '.1f')} s")
    if facts:
        out.append(f"<p>Design: {', '.join(facts)}.</p>")
    return "".join(out)


def _consistency(m: dict, design: dict) -> str:
    """A warning when metrics.json's simulated scores differ from the re-simulation here."""
    stored = case_scores(m.get("cases"))
    if not stored:
        return "<p class=meta>metrics.json holds no per-case scores to compare with.</p>"
    bad = []
    for n, (sig, ycp) in stored.items():
        if n not in design:
            continue
        ds, dy = design[n]
        if not (math.isclose(sig, ds, rel_tol=1e-3, abs_tol=1e-3)
                and math.isclose(ycp, dy, rel_tol=1e-3, abs_tol=1e-3)):
            bad.append(f"case {n}: metrics.json {_f(sig, '.3f')} % / {_f(ycp, '.3f')} nm, "
                       f"re-simulated {_f(ds, '.3f')} % / {_f(dy, '.3f')} nm")
    if bad:
        more = f"; and {len(bad) - 3} more case(s)" if len(bad) > 3 else ""
        return ('<div class="banner warn">metrics.json disagrees with the re-simulation of '
                f'controller.json: {escape("; ".join(bad[:3]) + more)}</div>')
    return "<p class=meta>The re-simulation of controller.json reproduces metrics.json's per-case scores.</p>"


def _verification(m: dict) -> str:
    ver = m.get("verification")
    if not isinstance(ver, dict):
        return "<p>metrics.json holds no verification.</p>"
    passed = ver.get("passed")
    head = (f'<p>Overall: {_status(passed)}</p>' if passed is not None else "")
    rows = [[escape(str(c.get("name", ""))), _status(c.get("passed")), escape(str(c.get("detail", "")))]
            for c in ver.get("checks") or [] if isinstance(c, dict)]
    return head + (_table(["check", "status", "detail"], rows, left=3) if rows else "")


def _smallest_magnitude(values):
    """The value of smallest magnitude (the worst margin in python-control's sense); NaN when none
    is a number."""
    return _worst(values, lambda vals: min(vals, key=abs))


def _case_table(data: ReportData) -> str:
    sims = data.sim_by_case
    rows, sig, ycp = [], [], []
    for a in data.analysis:
        r = sims.get(a.case.number)
        s, y = (r.three_sigma_pct, r.max_abs_ycp_nm) if r else (math.nan, math.nan)
        sig.append(s)
        ycp.append(y)
        m, p = a.margins, a.predicted_three_sigma
        rows.append([str(a.case.number), a.case.temperature, _f(a.case.pzt_gain, "g"), _f(s), _f(y),
                     _f(None if p is None else p.total),
                     _f(m.crossover_hz, ".0f"),
                     f"{_f(m.phase_margin_deg, '.1f')} @ {_f(m.phase_margin_hz, '.0f')}",
                     f"{_f(m.gain_margin_db, '.1f')} @ {_f(m.gain_margin_hz, '.0f')}",
                     f"{_f(m.disk_margin, '.3f')} (±{_f(m.disk_gain_margin_db, '.1f')} dB, "
                     f"±{_f(m.disk_phase_margin_deg, '.1f')}°)",
                     f"{_f(m.peak_sensitivity_db, '.2f')} @ {_f(m.peak_sensitivity_hz, '.0f')}",
                     _yes(a.stable_dsa), _yes(a.stable_vcm_only)])
    ms = [a.margins for a in data.analysis]
    an = data.analysis
    rows.append(["worst", "", "", _f(_worst(sig)), _f(_worst(ycp)),
                 _f(_worst([a.predicted_three_sigma.total for a in an if a.predicted_three_sigma is not None])),
                 _f(_worst([m.crossover_hz for m in ms], min), ".0f"),
                 _f(_smallest_magnitude([m.phase_margin_deg for m in ms]), ".1f"),
                 _f(_smallest_magnitude([m.gain_margin_db for m in ms]), ".1f"),
                 _f(_worst([m.disk_margin for m in ms], min), ".3f"),
                 _f(_worst([m.peak_sensitivity_db for m in ms]), ".2f"),
                 _yes(all(a.stable_dsa for a in an)), _yes(all(a.stable_vcm_only for a in an))])
    head = ["case", "temp.", "PZT gain", "3σ(y_c) [% Tp]", "max |y_cp| [nm]", "H2-predicted 3σ(y_d) [% Tp]",
            "crossover [Hz]", "PM [deg @ Hz]", "GM [dB @ Hz]", "disk margin α (gain, phase)",
            "peak |S| [dB @ Hz]", "DSA", "VCM only"]
    note = ("<p class=meta>3σ(y_c) and max |y_cp|: exact multi-rate simulation of controller.json over the "
            "benchmark's 1.0 s scoring window (built-in RRO). Margins and the H2 prediction of the sampled "
            "position (stable loops only) from the dual-stage loop on a 20,000-point grid. GM: the phase "
            "crossing (−180° mod 360°) whose gain margin is closest to 0 dB, negative when the loop gain "
            "there exceeds 1; PM: the gain crossing of smallest |PM| (both as python-control's "
            "stability_margins and MATLAB's margin); disk margin: the balanced disk margin α = "
            "1/max|S − 1/2| with the simultaneous gain and phase variations it tolerates. The worst row "
            "takes the maximum of scores and |S|, the minimum of crossover and disk margin and the margins "
            "of smallest magnitude.</p>")
    return _table(head, rows, left=2, classes=[None] * (len(rows) - 1) + ["worst"]) + note


def _scores(data: ReportData, *, dpi: int) -> str:
    refs = _reference_scores(data)
    cases = [a.case.number for a in data.analysis]
    missing = (math.nan, math.nan)
    series = {label: tuple([s.get(n, missing)[q] for n in cases] for q in (0, 1))
              for label, s in refs.items()}
    fig = F.fig_score_comparison(cases, series, stroke_limit_nm=PZT_STROKE_LIMIT_NM,
                                 title="max |y_cp| and 3σ(y_c) per case")
    head = ["case"] + [f"{escape(lbl)} {q}" for lbl in refs for q in ("3σ [%]", "|y_cp| [nm]")]
    rows = [[str(n)] + [_f(v) for lbl in refs for v in refs[lbl].get(n, missing)] for n in cases]
    return (_img(fig, "per-case scores", "Per-case max |y_cp| (left, PZT stroke limit dashed red) and "
                 "3σ(y_c) (right) for this design, the benchmark's example controllers and the seed paper "
                 f"(its last figure; its text quotes a worst 3σ of {R.PAPER_WORST_THREE_SIGMA_PCT_TEXT:g} %).",
                 dpi=dpi) + _table(head, rows))


def _closed_loop_fig(data: ReportData, which: str, *, dpi: int) -> str:
    m = data.inputs.metrics
    labels = [f"case {a.case.number}" for a in data.analysis]
    if which == "S":
        single, dual = data.vcm_only.S, data.dsa.S
        ylabel, what, ylim = "|S| [dB]", "disturbance to error sensitivity S (d → e)", (-80.0, 15.0)
    else:
        j = data.dsa.channel_names.index("vcm")
        single, dual = data.vcm_only.U[:, j], data.dsa.U[:, j]
        ylabel, what, ylim = "|U_vcm| [dB]", "disturbance to VCM input U_vcm (d → u_v)", None
    panels = [
        ("single stage (VCM only)", dict(zip(labels, single)), hinf_bounds(m, which, vcm_only=True)),
        ("dual stage (VCM + PZT)", dict(zip(labels, dual)), hinf_bounds(m, which, vcm_only=False)),
    ]
    fig = F.fig_closed_loop_pair(data.freq_hz, panels, ylabel=ylabel, ylim=ylim,
                                 title=f"{what}, all 9 cases")
    n_bounds = sum(len(p[2]) for p in panels)
    note = ("dashed: the H∞ inverse weights 1/|W| of the design" if n_bounds
            else "metrics.json holds no H∞ bounds on this map")
    unstable = [a.case.number for a in data.analysis if not a.stable_vcm_only]
    if unstable:
        note += (f". The VCM-only loop is unstable in case(s) {', '.join(map(str, unstable))}: there the "
                 "left curves are not disturbance gains")
    return _img(fig, f"{which} single and dual stage", f"|{which}| of the single-stage (left) and "
                f"dual-stage (right) loops for all 9 cases; {escape(note)}.", dpi=dpi)


def _open_loop(data: ReportData, *, dpi: int) -> str:
    labels = [f"case {a.case.number}" for a in data.analysis]
    fig = F.fig_loop_bode(data.freq_hz, dict(zip(labels, data.dsa.L)),
                          margins={lbl: a.margins for lbl, a in zip(labels, data.analysis)},
                          title="dual-stage open loop L = G_v K_v + G_p K_p")
    return _img(fig, "open loop bode", "Magnitude and unwrapped phase of the dual-stage open loop; dotted "
                "verticals and dots mark the crossovers; the legend lists crossover, phase and gain margins "
                "with their frequencies and the disk margin per case (from the 20,000-point analysis grid).",
                dpi=dpi)


def _traces(data: ReportData, *, dpi: int) -> str:
    if data.sim is None:
        return "<p>No stable case to simulate.</p>"
    n = int(round(TRACE_SECONDS / TS_FAST))
    t = data.sim.time_window[:n:TRACE_STEP]
    ycp = {f"case {r.case.number}": r.y_cp[:n:TRACE_STEP] * 1e9 for r in data.sim.cases}
    yc = {f"case {r.case.number}": r.y_c[:n:TRACE_STEP] * 1e9 for r in data.sim.cases}
    fig = F.fig_position_traces(t, ycp, yc, stroke_limit_nm=PZT_STROKE_LIMIT_NM,
                                track_pitch_nm=TRACK_PITCH * 1e9,
                                title="PZT output y_cp (top) and head position y_c (bottom)")
    raw = _img(fig, "time traces", f"Raw y_cp and y_c of all simulated cases over the first "
               f"{TRACE_SECONDS * 1e3:.1f} ms (two revolutions) of the scoring window; dashed red: the "
               f"±{PZT_STROKE_LIMIT_NM:g} nm PZT stroke.", dpi=dpi)
    t_all = data.sim.time_window
    labels = {f"case {r.case.number}": r for r in data.sim.cases}
    fig = F.fig_case_envelopes(
        t_all, {k: r.y_cp * 1e9 for k, r in labels.items()}, {k: r.y_c * 1e9 for k, r in labels.items()},
        stroke_limit_nm=PZT_STROKE_LIMIT_NM,
        subtitles={k: (f"{k} ({r.case.temperature}, PZT ×{r.case.pzt_gain:g}): "
                       f"3σ {r.three_sigma_pct:.2f} %, max |y_cp| {r.max_abs_ycp_nm:.1f} nm")
                   for k, r in labels.items()},
        title="y_c and y_cp over the whole scoring window, per case")
    env = _img(fig, "per-case envelopes", "Per case, the band between the minimum and the maximum of y_c "
               "(blue) and y_cp (orange) over bins of 1/600 of the 1.0 s scoring window: the whole trace at "
               "screen resolution.", dpi=dpi)
    return raw + env


def _spectrum(data: ReportData, *, dpi: int) -> str:
    if data.sim is None:
        return "<p>No stable case to simulate.</p>"
    spectra = {}
    for r in data.sim.cases:
        f, a = amplitude_spectral_density(r.y_c * 1e9, TS_FAST, nperseg=2**16)
        keep = f <= 1e5
        spectra[f"case {r.case.number}"] = (f[keep], a[keep])
    fig = F.fig_spectra(None, spectra, title="amplitude spectral density of y_c")
    fig.axes[0].set_xlim(10, 1e5)
    return _img(fig, "y_c spectrum", "Welch estimate (2^16-sample segments, 15 Hz resolution) of y_c over "
                "the scoring window, per case; the RRO shows as lines at multiples of 120 Hz.", dpi=dpi)


def _design(m: dict, *, dpi: int) -> str:
    out = []
    settings = m.get("settings")
    if isinstance(settings, dict) and settings:
        rows = [[escape(str(k)), escape(str(v))] for k, v in settings.items()]
        out.append("<h3>Settings</h3>" + _table(["setting", "value"], rows, left=2))
    timing = m.get("timing_s")
    if isinstance(timing, dict) and timing:
        rows = [[escape(str(k)), _f(v, ".2f")] for k, v in timing.items()]
        out.append("<h3>Timing</h3>" + _table(["phase", "time [s]"], rows))
    iters = [it for it in m.get("iterations") or [] if isinstance(it, dict)]
    if iters:
        rows = []
        for it in iters:
            groups = "; ".join(
                f"{escape(str(g.get('name', '')))}: {_f(g.get('worst'), '.3g')} / {_f(g.get('limit'), '.3g')}"
                for g in it.get("groups") or [] if isinstance(g, dict))
            rows.append([_f(it.get("index"), "d"), escape(str(it.get("kind", ""))),
                         escape(str(it.get("status", "—"))),
                         _f(it.get("objective"), ".6g"), _f(it.get("bound"), ".6g"),
                         _f(it.get("ipm_iterations"), "d"), _f(it.get("assemble_time_s"), ".2f"),
                         _f(it.get("solve_time_s"), ".2f"), _f(it.get("cones"), "d"), groups,
                         escape(str(it.get("note") or ""))])
        out.append("<h3>Iterations</h3>" + _table(
            ["#", "kind", "status", "objective", "bound", "IPM iterations", "assemble [s]", "solve [s]",
             "cones", "groups: worst / limit", "note"],
            rows, left=3))
    history = m.get("objective_history") or [it.get("objective") for it in iters]
    history = [v for v in history if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if history:
        bounds = None
        if iters and len(iters) == len(history):
            bounds = [it.get("bound") if isinstance(it.get("bound"), (int, float)) else math.nan
                      for it in iters]
        fig = F.fig_iterations(history, bounds=bounds)
        out.append(_img(fig, "objective history", "Objective per iteration (and the solver's bound).",
                        dpi=dpi))
    return "".join(out) or "<p>metrics.json holds no design settings or iteration log.</p>"
