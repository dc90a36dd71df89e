"""The self-contained HTML report of any design directory.

``render_report(dir)`` reads the design record ``dir/metrics.json`` and the controller, gets the plants
from the record's source (the measured FRD kept in the directory, or a model an extension has), recomputes
the closed loops (:mod:`.data`), draws the figures (:mod:`.figures`, embedded as base64 PNG) and writes
``dir/report.html`` atomically. The page loads nothing from outside: inline CSS, no scripts.

Every design gets the generic sections (summary, verification, margins, the plants G, open loop, Nyquist,
closed-loop maps with their bounds and the process sensitivities G_j S, the closed-loop step response
estimated from measured data on the bins of one period (:mod:`.step`), controller, settings and
iterations); each block of the record's extensions with a part in the report adds its sections
(:mod:`.extensions`).
"""

from __future__ import annotations

import gc
import math
from datetime import UTC, datetime
from html import escape
from pathlib import Path

import numpy as np

from .. import __version__
from ..io.files import atomic_write_text
from ..record import REPORT_FILE
from ..verify.checks import CheckKind
from . import figures as F
from . import step
from .data import Extension, ReportData, compute, load_inputs
from .extensions import extensions_of
from .markup import CSS, at, fmt, img, smallest_magnitude, status, table, worst

# entries of the record's timing_s that are counts, not seconds (the synthesis counts its solves there)
_TIMING_COUNTS = ("solves", "fallbacks")
PLANT_SIGMA = 2.0  # the measured plants' bands: ± this many standard deviations
# margins compared between the record and the loops recomputed on the same measured points
_COMPARED = ("crossover_hz", "gain_margin_db", "phase_margin_deg", "disk_margin", "peak_sensitivity_db")
# evidence of a check shown first, in these words
_EVIDENCE = {"points": "points", "independent_points": "independent points", "design_points": "design points",
             "pole_count_used": "pole count used", "declared_poles_at_one": "declared poles at z = 1",
             "grid": "grid", "evidence": "evidence"}
# evidence lists shown beside those: the closed-loop pole radii and the learning's spectral radii (as their
# largest), the winding numbers (each)
_RADII = ("pole_radius", "radius")
_WINDING = "winding_numbers"


def render_report(out_dir, *, n_freq: int = 2000, dpi: int = 100, now: datetime | None = None) -> Path:
    """Write ``out_dir/report.html`` for the design in ``out_dir`` and return its path.

    Parameters
    ----------
    out_dir : path
        A design directory: ``metrics.json``, ``controller.json`` (``controller.unverified.json`` when the
        record's status is not "verified") and, for measured data, the FRD file the record names.
    n_freq : int
        Points of the log frequency grid on which a model source is evaluated, over the record's band.
        Measured data are shown on exactly their measured points.
    dpi : int
        Resolution of the embedded PNG figures.
    now : datetime, optional
        Time stamp printed in the report (default: the current UTC time).

    Raises
    ------
    ValidationError
        When a file is missing or malformed (the message names it).
    """
    # matplotlib's artists are ~10^5 objects in reference cycles: with the cyclic garbage collector on, its
    # collections, each walking every live object, take a fifth of the time; the figures are freed after
    gc_enabled = gc.isenabled()
    gc.disable()
    try:
        inputs = load_inputs(out_dir)
        extensions = extensions_of(inputs.record)
        data = compute(inputs, n_freq=n_freq, extensions=extensions)
        page = _page(data, extensions, dpi=dpi, now=now or datetime.now(UTC))
    finally:
        if gc_enabled:
            gc.enable()
    path = Path(out_dir) / REPORT_FILE
    atomic_write_text(path, page)
    return path


def _page(data: ReportData, extensions: tuple[Extension, ...], *, dpi: int, now: datetime) -> str:
    sections = [
        ("summary", "Summary", _summary(data)),
        ("verification", "Verification", _verification(data)),
        ("margins", "Loop margins", _margins(data)),
        ("plants", "Plants G", _plants(data, dpi=dpi)),
        ("open-loop", "Open loop L = Σ G_j K_j", _open_loop(data, dpi=dpi)),
        ("nyquist", "Nyquist plot of L", _nyquist(data, dpi=dpi)),
        ("closed-loop", "Closed-loop maps |S|, |T|, |U| and the bounds", _closed_loop(data, dpi=dpi)),
        ("step", "Closed-loop step response from the data", step.section(data, dpi=dpi)),
        ("controller", "Controller K", _controller(data, dpi=dpi)),
    ]
    sections[1:1] = [e.lead(data) for e in extensions if e.lead is not None]
    for e in extensions:
        sections += e.sections(data, dpi=dpi)
    sections.append(("design", "Design settings and iterations", _design(data, dpi=dpi)))
    nav = "".join(f'<a href="#{sid}">{escape(title)}</a>' for sid, title, _ in sections)
    body = "".join(f'<section id="{sid}"><h2>{escape(title)}</h2>{html}</section>'
                   for sid, title, html in sections)
    K = data.inputs.controller
    src = data.record["source"]
    name = escape(str(src.get("description") or src["kind"]))
    meta = (f"generated {now.strftime('%Y-%m-%d %H:%M UTC')} by frdsynth {escape(__version__)} · "
            f"design directory <code>{escape(str(data.inputs.source_dir))}</code> · "
            f"<code>{escape(data.inputs.controller_file)}</code>: order {K.order}, channels "
            f"{escape(', '.join(K.channel_names))}, Ts {_ts(K.Ts)}")
    return ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
            f"<title>frdsynth design report: {name}</title>"
            f"<style>{CSS}</style></head><body>"
            f"<h1>frdsynth design report: {name}</h1>"
            f'<p class=meta>{meta}</p><nav>{nav}</nav>{body}</body></html>\n')


def _ts(Ts: float) -> str:
    return f"{Ts * 1e6:.3f} µs" if Ts < 1e-3 else f"{Ts * 1e3:.4g} ms"


def _grid_words(data: ReportData) -> str:
    f = data.frd.freq_hz
    if data.measured:
        return (f"on the {f.size} measured points ({fmt(f[0], 'hz')} Hz .. {fmt(f[-1], 'hz')} Hz, lines through "
                "the points, nothing interpolated)")
    return f"on {f.size} log-spaced frequencies of the model ({fmt(f[0], 'hz')} Hz .. {fmt(f[-1], 'hz')} Hz)"


# ---------------------------------------------------------------- summary


def _checks(data: ReportData) -> list[dict]:
    return [c for c in data.record["verification"].get("checks") or [] if isinstance(c, dict)]


def _banner(data: ReportData) -> str:
    checks = _checks(data)
    st = data.inputs.status
    if st == "verified":
        return (f'<div class="banner ok">VERIFIED: all {len(checks)} checks passed; this report shows '
                f"{escape(data.inputs.controller_file)}.</div>")
    parts = []
    for word, what in (("failed", "failed"), ("unverified", "could not be decided")):
        names = [escape(str(c.get("name", ""))) for c in checks if c.get("status") == word]
        if names:
            parts.append(f"{len(names)} of {len(checks)} checks {what} ({'; '.join(names)})")
    return (f'<div class="banner bad">{st.upper()}: {"; ".join(parts) or "see Verification"}. This report '
            f"shows {escape(data.inputs.controller_file)}, a controller that is not verified.</div>")


def _summary(data: ReportData) -> str:
    return "".join([_banner(data), "<h3>H∞ constraints: worst level over the plants</h3>", _hinf_table(data),
                    _objective_table(data), "<h3>Worst loop margins over the plants</h3>", _worst_margins(data),
                    "<h3>Plant source and settings</h3>", _source(data)])


def _loop_words(actuators) -> str:
    return "all actuators" if not actuators else " + ".join(actuators) + " only"


def _plant_words(plants) -> str:
    """A group's plants (indices from 0 in the record) numbered as in the spec file (from 1), or "all"."""
    if not plants:
        return "all"
    return ", ".join(str(p + 1) if isinstance(p, int) and not isinstance(p, bool) else str(p) for p in plants)


def _hinf_table(data: ReportData) -> str:
    """Per spec constraint: the largest max |W M| over the plants (record, verification grid)."""
    # a bound's check is named as its constraint (a record without kinds: any check of that name)
    status_of = {c.get("name"): c.get("status") for c in _checks(data) if c.get("kind") in (None, CheckKind.HINF.value)}
    rows = []
    for c in data.record["spec"].get("hinf") or []:
        if not isinstance(c, dict):
            continue
        name = c.get("name")
        lvl, plant = _worst_level(data, "hinf", name)
        level = lvl.get("level")
        db = -20 * math.log10(level) if isinstance(level, (int, float)) and level > 0 else None
        mp = escape(str(c.get("map", ""))) + (f"<sub>{escape(str(c['channel']))}</sub>" if c.get("channel") else "")
        rows.append([escape(str(name)), mp, escape(_loop_words(c.get("actuators"))),
                     escape(_plant_words(c.get("plants"))), fmt(level, ".4f"),
                     fmt(db, ".2f"), escape(str(plant)), fmt(lvl.get("freq_hz"), "hz"),
                     status(status_of.get(name, ""))])
    if not rows:
        return "<p>The specification has no H∞ constraint.</p>"
    return table(["constraint", "map", "loop", "plants", "worst max |W M|", "margin to the bound [dB]", "plant",
                  "at [Hz]", "check"], rows, left=4) + (
        "<p class=meta>max over frequency of |W M| (the map over its bound; ≤ 1 meets the constraint) on the "
        "verification grid, for the worst plant, and how far below the bound that is; check: the "
        "verification's status of the constraint.</p>")


def _worst_level(data: ReportData, key: str, name) -> tuple[dict, str]:
    """The record's largest level of group ``name`` over the plants (``plants[i][key][name]``: {level,
    freq_hz}) and that plant's name."""
    levels = [(p[key][name], p["plant"]) for p in data.record["plants"]
              if isinstance(p.get(key), dict) and isinstance(p[key].get(name), dict)]
    return max(levels, key=lambda v: v[0].get("level") or -math.inf, default=({}, "—"))


def _objective_table(data: ReportData) -> str:
    """Per H-infinity objective: the largest max |W M| over the plants (record, verification grid)."""
    rows = []
    for c in data.record["spec"].get("hinf_objective") or []:
        if not isinstance(c, dict):
            continue
        lvl, plant = _worst_level(data, "hinf_objective", c.get("name"))
        level = lvl.get("level")
        db = 20 * math.log10(level) if isinstance(level, (int, float)) and level > 0 else None
        rows.append([escape(str(c.get("name", ""))), escape(_map_words(c)), escape(_loop_words(c.get("actuators"))),
                     fmt(c.get("scale"), "g"), fmt(level, ".4f"), fmt(db, ".2f"), escape(str(plant)),
                     fmt(lvl.get("freq_hz"), "hz")])
    if not rows:
        return ""
    return ("<h3>H∞ objectives: worst level over the plants</h3>"
            + table(["objective", "map", "loop", "scale", "worst max |W M|", "[dB]", "plant", "at [Hz]"], rows, left=3)
            + "<p class=meta>max over frequency of |W M| on the verification grid, for the worst plant; the design "
              "minimised scale · (its largest level on the design grid)² (no bound: no check).</p>")


def _map_words(c: dict) -> str:
    return str(c.get("map", "")) + (f"_{c['channel']}" if c.get("channel") else "")


def _worst_margins(data: ReportData) -> str:
    names = data.frd.plant_names
    ms = data.margins

    def pick(values, chooser):
        v = chooser(values)
        return v, (names[values.index(v)] if not math.isnan(v) else "—")

    rows = []
    for label, values, chooser, spec, hz in (
        ("crossover [Hz]", [m.crossover_hz for m in ms], lambda v: worst(v, min), "hz", None),
        ("gain margin [dB]", [m.gain_margin_db for m in ms], smallest_magnitude, ".2f", "gain_margin_hz"),
        ("phase margin [deg]", [m.phase_margin_deg for m in ms], smallest_magnitude, ".1f", "phase_margin_hz"),
        ("disk margin α", [m.disk_margin for m in ms], lambda v: worst(v, min), ".3f", "disk_margin_hz"),
        ("peak |S| [dB]", [m.peak_sensitivity_db for m in ms], worst, ".2f", "peak_sensitivity_hz"),
    ):
        v, plant = pick(values, chooser)
        f_hz = getattr(ms[names.index(plant)], hz) if hz and plant != "—" else None
        extra = ""
        if label.startswith("disk") and plant != "—":
            m = ms[names.index(plant)]
            extra = f" (±{fmt(m.disk_gain_margin_db, '.2f')} dB, ±{fmt(m.disk_phase_margin_deg, '.1f')}°)"
        rows.append([label, fmt(v, spec) + extra, escape(plant), fmt(f_hz, "hz") if hz else "—"])
    return table(["margin", "worst", "plant", "at [Hz]"], rows, left=1) + (
        "<p class=meta>The smallest crossover and disk margin, the gain and phase margins of smallest "
        "magnitude and the largest |S| over the plants (the record's margins, on the verification grid).</p>")


def _source(data: ReportData) -> str:
    src, s = data.record["source"], data.record.get("settings") or {}
    f = data.frd.freq_hz
    rows = [["plant source", escape(f"{src['kind']}: {src.get('description', '')}")],
            ["plants", escape(", ".join(data.frd.plant_names))],
            ["channels", escape(", ".join(data.frd.channel_names))],
            ["Ts", _ts(data.frd.Ts)],
            ["shown on", escape(_grid_words(data))]]
    if src.get("files"):
        rows.append(["measured files", "<br>".join(f"<code>{escape(str(p))}</code>" for p in src["files"])])
    if src.get("data_file"):
        rows.append(["FRD kept with the design",
                     f"<code>{escape(str(src['data_file']))}</code> ({src.get('points', f.size)} points)"])
    for key, label in (("order", "controller order"), ("iterations", "H2 iterations"), ("solver", "solver"),
                       ("design_points", "design points"), ("verify_points", "verification points"),
                       ("poles_at_one", "poles at z = 1"), ("fixed_integrator", "fixed integrator"),
                       ("preset", "preset"), ("spec_file", "specification file")):
        if key in s:
            rows.append([label, escape(str(s[key]))])
    return table(None, rows, left=2)


# ---------------------------------------------------------------- verification and margins


def _evidence_text(key: str, v) -> str | None:
    """One evidence value in words; None for nested structures."""
    if isinstance(v, list) and v and all(isinstance(x, (int, float)) for x in v):
        if key in _RADII:
            return f"max {max(v):.6f} of {len(v)}"
        if key == _WINDING:  # whole numbers up to rounding: -1e-9 is 0, and -0.0 prints as 0
            v = [round(x, 2) + 0.0 for x in v]
        return ", ".join(f"{x:.3g}" for x in v[:9]) + (" …" if len(v) > 9 else "")
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (dict, list)):
        return None
    return str(v)


def _evidence(ev) -> str:
    """The key evidence of a check (points, independent points, the pole count used, ...) and the rest
    behind a disclosure."""
    if not isinstance(ev, dict):
        return ""
    parts = {True: [], False: []}
    for k in [k for k in _EVIDENCE if k in ev] + [k for k in ev if k not in _EVIDENCE]:
        text = _evidence_text(k, ev[k])
        if text is not None:
            key = k in _EVIDENCE or k in _RADII or k == _WINDING
            parts[key].append(f"{escape(_EVIDENCE.get(k, k.replace('_', ' ')))}: {escape(text)}")
    out = "<br>".join(parts[True])
    if parts[False]:
        out += "<details><summary>more</summary>" + "<br>".join(parts[False]) + "</details>"
    return out


def _verification(data: ReportData) -> str:
    ver = data.record["verification"]
    rows = [[escape(str(c.get("name", ""))), status(c.get("status", "")), escape(str(c.get("detail", ""))),
             _evidence(c.get("evidence"))] for c in _checks(data)]
    head = f"<p>Overall: {status(ver.get('status', ''))} ({len(rows)} checks)</p>"
    if not rows:
        return head + "<p>The record holds no checks.</p>"
    return head + table(["check", "status", "detail", "key evidence"], rows, left=4, nowrap={3}) + (
        "<p class=meta>passed: shown on independent evidence; FAILED: violated; UNVERIFIED: the evidence "
        "cannot decide. Independent points are verification points the design did not use.</p>")


def _margin_row(name: str, m) -> list[str]:
    return [escape(name), fmt(m.crossover_hz, "hz"), at(m.gain_margin_db, m.gain_margin_hz, ".2f"),
            at(m.phase_margin_deg, m.phase_margin_hz, ".1f"),
            (f"{fmt(m.disk_margin, '.3f')} (±{fmt(m.disk_gain_margin_db, '.2f')} dB, "
             f"±{fmt(m.disk_phase_margin_deg, '.1f')}°) @ {fmt(m.disk_margin_hz, 'hz')}"),
            at(m.peak_sensitivity_db, m.peak_sensitivity_hz, ".2f"), fmt(m.modulus_margin, ".3f")]


def _margins(data: ReportData) -> str:
    ms = data.margins
    rows = [_margin_row(n, m) for n, m in zip(data.frd.plant_names, ms)]
    rows.append(["worst", fmt(worst([m.crossover_hz for m in ms], min), "hz"),
                 fmt(smallest_magnitude([m.gain_margin_db for m in ms]), ".2f"),
                 fmt(smallest_magnitude([m.phase_margin_deg for m in ms]), ".1f"),
                 fmt(worst([m.disk_margin for m in ms], min), ".3f"),
                 fmt(worst([m.peak_sensitivity_db for m in ms]), ".2f"),
                 fmt(worst([m.modulus_margin for m in ms], min), ".3f")])
    out = [table(["plant", "crossover [Hz]", "GM [dB @ Hz]", "PM [deg @ Hz]", "disk margin α (gain, phase) @ Hz",
                  "peak |S| [dB @ Hz]", "1/max|S|"], rows, left=1, classes=[None] * len(ms) + ["worst"]),
           ("<p class=meta>The record's margins of the loop with every actuator, on the verification grid "
            f"({fmt((data.record.get('settings') or {}).get('verify_points'), 'd')} points). GM: the phase crossing "
            "(−180° mod 360°) whose gain margin is closest to 0 dB, negative when |L| > 1 there; PM: the gain "
            "crossing of smallest |PM| (python-control's stability_margins, MATLAB's margin); disk margin: the "
            "balanced α = 1/max|S − 1/2| with the simultaneous gain and phase variations it tolerates. "
            "Margins are stability margins only for a stable closed loop (see Verification).</p>")]
    crossings = [[escape(n), _crossing_list(m.gain_crossings, "PM", "°"), _crossing_list(m.phase_crossings, "GM", " dB")]
                 for n, m in zip(data.frd.plant_names, ms)]
    out.append("<details><summary>All gain and phase crossings per plant</summary>"
               + table(["plant", "gain crossings |L| = 1 (PM)", "phase crossings ∠L = −180° mod 360° (GM)"],
                       crossings, left=3) + "</details>")
    out.append(_consistency(data))
    return "".join(out)


def _crossing_list(crossings, what: str, unit: str) -> str:
    if not crossings:
        return "none"
    return "; ".join(f"{fmt(c.freq_hz, 'hz')} Hz: {what} {fmt(c.margin, '.1f')}{unit}" for c in crossings)


def _consistency(data: ReportData) -> str:
    """On measured data the report's grid is the verification grid: the recomputed margins must be the
    record's."""
    if not (data.measured and data.frd.omega.size == (data.record.get("settings") or {}).get("verify_points")):
        return ""
    bad = []
    for name, rec, new in zip(data.frd.plant_names, data.margins, data.recomputed):
        for key in _COMPARED:
            a, b = getattr(rec, key), getattr(new, key)
            if not (a == b or math.isclose(a, b, rel_tol=1e-6, abs_tol=1e-9)):
                bad.append(f"{name} {key}: record {a:.6g}, recomputed {b:.6g}")
    if bad:
        more = f"; and {len(bad) - 4} more" if len(bad) > 4 else ""
        return ('<div class="banner warn">The closed loops recomputed from the controller and the kept FRD '
                f'disagree with the record: {escape("; ".join(bad[:4]) + more)}</div>')
    return (f"<p class=meta>The closed loops recomputed here from the controller and the {data.frd.omega.size} "
            "kept measured points reproduce the record's margins.</p>")


# ---------------------------------------------------------------- frequency-response figures


def _plants(data: ReportData, *, dpi: int) -> str:
    frd = data.frd
    band = (f" Shaded: every response within {PLANT_SIGMA:g} standard deviations of the measurement (a disk of "
            f"radius {PLANT_SIGMA:g}σ around each point: the magnitude from |G| − {PLANT_SIGMA:g}σ to |G| + "
            f"{PLANT_SIGMA:g}σ, the phase ± asin({PLANT_SIGMA:g}σ/|G|), all phases where {PLANT_SIGMA:g}σ ≥ |G|)."
            if frd.has_std else (" The data carry no standard deviation." if data.measured else ""))
    fig = F.fig_plant_bode(frd, title="plants G per channel", sigma=PLANT_SIGMA)
    return img(fig, "plants bode", f"Magnitude and unwrapped phase of every plant and channel "
               f"{escape(_grid_words(data))}; colour: plant, line style: channel.{escape(band)}", dpi=dpi)


def _open_loop(data: ReportData, *, dpi: int) -> str:
    names = data.frd.plant_names
    L = dict(zip(names, data.loops[0].cl.L))
    fig = F.fig_loop_bode(data.frd.freq_hz, L, margins=dict(zip(names, data.margins)),
                          title=f"open loop L with {data.loops[0].label}, per plant")
    return img(fig, "open loop bode", f"Magnitude and unwrapped phase of L per plant {escape(_grid_words(data))}. "
               "Circles: crossovers; bars: the gain margin (from 0 dB down to |L| at the phase crossing) and the "
               "phase margin (from −180° to ∠L at the gain crossing), at the record's frequencies. The phase is "
               "shifted by a multiple of 360° to lie in (−360°, 0] at the crossover; its axis spans the "
               f"frequencies where |L| ≥ {F.RELEVANT_LOOP_GAIN_DB:g} dB and the −180° lines are drawn where the "
               "phase reaches them.", dpi=dpi)


def _nyquist(data: ReportData, *, dpi: int) -> str:
    L = dict(zip(data.frd.plant_names, data.loops[0].cl.L))
    s_db = data.s_bound_db()
    fig = F.fig_nyquist(L, s_bound_db=s_db, title=f"Nyquist plot of L with {data.loops[0].label} (ω > 0)")
    bound = (f"dashed red: the circle |1 + L| = {10 ** (-s_db / 20):.2f} of the spec's tightest constant bound "
             f"|S| ≤ {s_db:.1f} dB, which the curves must not enter" if s_db is not None
             else "the spec has no constant |S| bound on this loop, so no |S| circle is drawn")
    return img(fig, "nyquist", "L per plant for positive frequencies " + escape(_grid_words(data))
               + ". Left: the linear view around the unit circle, curves clipped at its border. Right: the whole "
               "curve with its radius compressed to log₂(1 + |L|), which keeps the unit circle and −1 in place "
               "(dotted rings at |L| = 10, 100, ...). Crosses: the point of each curve closest to −1 (the peak "
               f"of |S|); {escape(bound)}.", dpi=dpi)


def _map_panels(data: ReportData, loop) -> tuple[list, list[str]]:
    """The panels (S, T, U and the process sensitivity G S of each active channel, Y where constrained, ...)
    of one loop and the names of its constraints without a bound curve in the record."""
    names = data.frd.plant_names
    maps = [("S", None), ("T", None)] + [("U", ch) for ch in loop.actuators] + [("GS", ch) for ch in loop.actuators]
    for c in (data.record["spec"].get("hinf") or []) + (data.record["spec"].get("hinf_objective") or []):
        if not isinstance(c, dict):
            continue
        key = (c.get("map"), c.get("channel"))
        acts = tuple(ch for ch in data.frd.channel_names if c.get("actuators") is None or ch in c["actuators"])
        if acts == loop.actuators and key not in maps and key[0] in ("S", "T", "U", "Y"):
            maps.append(key)
    panels = []
    for map_name, ch in maps:
        if map_name == "GS":  # no constraint bounds it: the spec's maps are S, T, U and Y
            label, response, bounds = f"|G_{ch} S|", data.process_sensitivity(loop, ch), []
        else:
            label, response = f"|{map_name}{'_' + ch if ch else ''}|", loop.response(map_name, ch)
            bounds = [(b.name + (f" (plants {_plant_words(b.plants)})" if b.plants else ""), b.freq_hz, b.bound_db)
                      for b in data.bounds_on(loop, map_name, ch)]
        panels.append((f"{label}: {_MAP_WORDS[map_name].format(ch=ch)}", f"{label} [dB]",
                       dict(zip(names, response)), bounds))
    drawn = {b.name for b in data.bounds}
    missing = [c.get("name") for c in data.record["spec"].get("hinf") or [] if isinstance(c, dict)
               and c.get("name") not in drawn and _subset_of(c, data) == loop.actuators]
    return panels, missing


def _subset_of(c: dict, data: ReportData) -> tuple[str, ...]:
    return tuple(ch for ch in data.frd.channel_names if c.get("actuators") is None or ch in c["actuators"])


_MAP_WORDS = {"S": "d → e", "T": "d → y", "U": "K_{ch} S, d → u_{ch}", "Y": "G_{ch} K_{ch} S, d → output of {ch}",
              "GS": "process sensitivity, input disturbance of {ch} → y"}


def _closed_loop(data: ReportData, *, dpi: int) -> str:
    out = []
    for loop in data.loops:
        panels, missing = _map_panels(data, loop)
        fig = F.fig_closed_loop_maps(data.frd.freq_hz, panels, title=f"closed loop with {loop.label}, all plants")
        n_bounds = sum(len(p[3]) for p in panels)
        note = ("dashed: the H∞ bounds 1/|W| of the record on this loop" if n_bounds
                else "the spec bounds no map of this loop")
        if missing:
            note += f"; no bound curve in the record for {', '.join(map(str, missing))}"
        out.append(f"<h3>{escape(loop.label)}</h3>" + img(
            fig, f"closed-loop maps {loop.label}", f"Sensitivity S (d → e), complementary sensitivity T, the "
            f"controller outputs U_j = K_j S and the process sensitivities G_j S (a disturbance at the input of "
            f"actuator j → the output) of the loop with {escape(loop.label)}, every plant, "
            f"{escape(_grid_words(data))}; {escape(note)}.", dpi=dpi))
    return "".join(out)


def _controller(data: ReportData, *, dpi: int) -> str:
    K = data.inputs.controller
    fig = F.fig_controller_bode(data.frd.freq_hz, dict(zip(data.frd.channel_names, data.K)),
                                title=f"controller K per channel (order {K.order})")
    poles = K.poles()
    radius = float(np.max(np.abs(poles))) if np.size(poles) else math.nan
    return img(fig, "controller bode", f"Frequency response of each channel of "
               f"{escape(data.inputs.controller_file)} {escape(_grid_words(data))}; the phase is unwrapped. "
               f"Largest controller pole radius {fmt(radius, '.6f')}.", dpi=dpi)


# ---------------------------------------------------------------- design settings


def _design(data: ReportData, *, dpi: int) -> str:
    r = data.record
    out = []
    settings = r.get("settings") or {}
    if settings:
        out.append("<h3>Settings</h3>" + table(["setting", "value"],
                                                [[escape(str(k)), escape(str(v))] for k, v in settings.items()],
                                                left=2))
    out.append(_spec_tables(r["spec"], settings.get("spec_file")))
    out.append(_poles_table(r.get("poles_at_one")))
    out.append(_h2_table(data))
    iters = [it for it in r.get("iterations") or [] if isinstance(it, dict)]
    with_levels = bool(r["spec"].get("hinf_objective"))
    if iters:
        rows = []
        for it in iters:
            groups = "; ".join(f"{escape(str(g.get('name', '')))}: {fmt(g.get('worst'), '.3g')} / "
                               f"{fmt(g.get('limit'), '.3g')}" for g in it.get("groups") or [] if isinstance(g, dict))
            levels = "; ".join(f"{escape(str(v.get('name', '')))}: {fmt(v.get('level'), '.4g')} at "
                               f"{fmt(v.get('freq_hz'), 'hz')} Hz ({escape(str(v.get('plant', '')))})"
                               for v in it.get("levels") or [] if isinstance(v, dict))
            rows.append([fmt(it.get("index"), "d"), escape(str(it.get("kind", ""))),
                         escape(str(it.get("status", "—"))), fmt(it.get("objective"), ".6g"),
                         fmt(it.get("bound"), ".6g"), fmt(it.get("ipm_iterations"), "d"),
                         fmt(it.get("assemble_time_s"), ".2f"), fmt(it.get("solve_time_s"), ".2f"),
                         fmt(it.get("cones"), "d"), groups] + ([levels] if with_levels else [])
                        + [escape(str(it.get("note") or ""))])
        header = ["#", "kind", "status", "objective", "bound", "IPM iterations", "assemble [s]", "solve [s]",
                  "cones", "groups: worst / limit"] + (["H∞ objectives: max |W M|"] if with_levels else []) + ["note"]
        out.append("<h3>Iterations</h3>" + table(header, rows, left={1, 2} | set(range(9, len(header)))))
    history = [v for v in r.get("objective_history") or [] if isinstance(v, (int, float)) and not isinstance(v, bool)]
    if history:
        bounds = None
        if len(iters) == len(history):
            # the initial controller's solve is a feasibility problem: its "bound" is no bound of the objective
            bounds = [it.get("bound") if it.get("kind") != "initial" and isinstance(it.get("bound"), (int, float))
                      else math.nan for it in iters]
        what = ("the plant-averaged H2 terms plus scale · (largest level)² of every H∞ objective, a weighted sum"
                if with_levels and r["spec"].get("objective") else
                "scale · (largest level)² of every H∞ objective" if with_levels else "the plant-averaged H2 terms")
        out.append(img(F.fig_iterations(history, bounds=bounds), "objective history",
                       f"The true objective ({what}) after each solve (iteration 0: the initial controller) and the "
                       "solver's bound of the linearised problem.", dpi=dpi))
    timing = r.get("timing_s") or {}
    if timing:
        counts = {k: v for k, v in timing.items() if k in _TIMING_COUNTS and isinstance(v, (int, float))}
        rows = [[escape(str(k)), fmt(v, ".2f")] for k, v in timing.items() if k not in counts]
        out.append("<h3>Timing</h3>" + table(["phase", "time [s]"], rows))
        if counts:
            out.append("<p class=meta>Counts: " + ", ".join(f"{escape(str(k))} {v:.0f}" for k, v in counts.items())
                       + ".</p>")
    return "".join(out)


def _spec_tables(spec: dict, spec_file) -> str:
    # the spec's name is its file's stem ("spec" for spec.toml): the file says more, where there is one
    origin = f" (<code>{escape(str(spec_file))}</code>)" if spec_file else (
        f": {escape(str(spec['name']))}" if spec.get("name") else "")
    out = [f"<h3>Specification{origin}</h3>"]
    rows = [[escape(str(c.get("name", ""))), escape(str(c.get("map", ""))), escape(str(c.get("channel") or "—")),
             escape(_loop_words(c.get("actuators"))), escape(_plant_words(c.get("plants")))]
            for c in spec.get("hinf") or [] if isinstance(c, dict)]
    if rows:
        out.append(table(["H∞ constraint", "map", "channel", "loop", "plants"], rows, left=5))
    rows = [[escape(str(c.get("name", ""))), escape(str(c.get("map", ""))), escape(str(c.get("channel") or "—")),
             escape(_loop_words(c.get("actuators"))), escape(_plant_words(c.get("plants"))), fmt(c.get("scale"), "g")]
            for c in spec.get("hinf_objective") or [] if isinstance(c, dict)]
    if rows:
        out.append(table(["H∞ objective: minimise scale · ‖W M‖∞²", "map", "channel", "loop", "plants", "scale"],
                         rows, left=5))
    if spec.get("objective"):
        plus = " plus the H∞ objectives (a weighted sum)" if rows else ""
        out.append(f"<p>Objective: the H2 terms {escape(', '.join(map(str, spec['objective'])))}{plus}.</p>")
    rows = [[escape(str(h.get("name", ""))), fmt(h.get("bound"), ".6g"), escape(str(h.get("mode", ""))),
             escape(", ".join(map(str, h.get("terms") or [])))] for h in spec.get("h2") or [] if isinstance(h, dict)]
    if rows:
        out.append(table(["H2 constraint", "bound", "mode", "terms"], rows, left=1))
    return "".join(out)


def _poles_table(poles) -> str:
    if not isinstance(poles, dict):
        return ""
    rows = []
    for ch in poles.get("channels") or []:
        if not isinstance(ch, dict):
            continue
        slopes = [s for s in ch.get("slope_db_per_decade") or [] if isinstance(s, (int, float))]
        rows.append([escape(str(ch.get("channel", ""))), fmt(ch.get("count"), "d"),
                     f"{fmt(min(slopes), '.1f')} .. {fmt(max(slopes), '.1f')}" if slopes else "—",
                     fmt(ch.get("points"), "d"), escape(str(ch.get("reason") or ""))])
    if not rows:
        return ""
    return (f"<h3>Poles at z = 1 read from the data (below {fmt(poles.get('f_low_hz'), 'hz')} Hz)</h3>"
            + table(["channel", "count", "slope [dB/decade] over the plants", "points", "reason"], rows, left=1))


def _h2_table(data: ReportData) -> str:
    plants = [p for p in data.record["plants"] if isinstance(p.get("h2_terms"), dict) and p["h2_terms"]]
    if not plants:
        return ""
    terms = list(plants[0]["h2_terms"])
    rows = [[escape(p["plant"])] + [fmt(p["h2_terms"].get(t), ".5g") for t in terms] for p in plants]
    return ("<h3>H2 terms per plant (design grid, design units)</h3>"
            + table(["plant"] + [escape(t) for t in terms], rows))
