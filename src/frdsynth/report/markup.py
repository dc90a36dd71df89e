"""HTML building blocks of the design report: the inline style sheet, number formatting, tables, status
badges and figures embedded as base64 PNG. Nothing here loads anything from outside the page."""

from __future__ import annotations

import base64
import io
import math
from html import escape

import numpy as np

from ..formatting import hz

CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;margin:0 auto;max-width:1180px;
padding:0 24px 48px;color:#1d232a;line-height:1.4}
h1{font-size:1.6em;margin:24px 0 4px}h2{font-size:1.25em;border-bottom:2px solid #d7dde3;
padding-bottom:3px;margin-top:34px}h3{font-size:1.05em;margin:18px 0 6px}
.meta{color:#56616d;font-size:.9em;margin:0 0 12px}
table{border-collapse:collapse;font-size:.86em;margin:8px 0 12px}
th,td{border:1px solid #ccd3da;padding:3px 8px;text-align:right;vertical-align:top}
th{background:#eef2f5}td.l,th.l{text-align:left}
tr.worst td{font-weight:bold;background:#f6f7f9}
.passed{color:#1a7f37;font-weight:bold}
.failed{color:#fff;background:#cf222e;font-weight:bold;padding:0 6px;border-radius:3px}
.unverified{color:#fff;background:#9a6700;font-weight:bold;padding:0 6px;border-radius:3px}
.banner{padding:10px 14px;border-radius:6px;font-weight:bold;font-size:1.05em;margin:10px 0}
.banner.ok{background:#dafbe1;border:1px solid #1a7f37;color:#116329}
.banner.bad{background:#ffebe9;border:2px solid #cf222e;color:#a40e26}
.banner.warn{background:#fff8c5;border:1px solid #bf8700;color:#6c4b00;font-weight:normal;font-size:.95em}
figure{margin:14px 0}figure img{max-width:100%;border:1px solid #e4e8ec}
figcaption{font-size:.85em;color:#56616d;margin-top:4px}
details{margin:6px 0 12px}summary{cursor:pointer;color:#0b57b0}
nav{font-size:.9em}nav a{margin-right:12px}
code{font-size:.92em}td.nw{white-space:nowrap}
"""

STATUS_WORDS = {"passed": "passed", "failed": "FAILED", "unverified": "UNVERIFIED"}


def fmt(x, spec: str = ".2f") -> str:
    """A number for a table cell: "—" for None and NaN, "∞" for infinity; anything else escaped. ``spec``
    "hz": a frequency in Hz (:func:`frdsynth.formatting.hz`)."""
    if x is None or isinstance(x, bool) or not isinstance(x, (int, float, np.floating, np.integer)):
        return "—" if x is None else escape(str(x))
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    if spec == "hz":
        return hz(x)
    try:
        text = format(x, spec)
    except ValueError:  # e.g. a float where an integer format was asked for
        text = format(x, "g")
    # a value that rounds to zero is 0, whatever its sign: "-0.0" reads as a result of its own
    return text[1:] if text.startswith("-") and not any(c in "123456789" for c in text.split("e")[0]) else text


def at(value, freq_hz, spec: str = ".1f") -> str:
    """``value @ freq_hz`` (:func:`frdsynth.formatting.hz`), or "none" when there is no frequency (no crossing)."""
    if freq_hz is None or not np.isfinite(freq_hz):
        return "none"
    return f"{fmt(value, spec)} @ {fmt(freq_hz, 'hz')}"


def status(word) -> str:
    """A check's status (passed, failed, unverified) as a styled badge."""
    w = str(word)
    if w not in STATUS_WORDS:
        return escape(w) if w else "—"
    return f'<span class="{w}">{STATUS_WORDS[w]}</span>'


def table(head, rows, *, left=1, classes=None, nowrap=()) -> str:
    """``head``: header cells (None: no header row); ``rows``: lists of HTML cells (already escaped);
    ``left``: the number of leading columns to left-align, or the set of column indices to; ``classes``:
    optional row classes (None for none); ``nowrap``: indices of the columns whose lines do not wrap."""
    lefts = set(range(left)) if isinstance(left, int) else set(left)

    def cells(tag, values):
        out = []
        for j, v in enumerate(values):
            cls = " ".join(c for c, on in (("l", j in lefts), ("nw", j in nowrap)) if on)
            attr = f' class="{cls}"' if cls else ""
            out.append(f"<{tag}{attr}>{v}</{tag}>")
        return "".join(out)
    body = []
    for i, r in enumerate(rows):
        attr = f' class="{classes[i]}"' if classes and classes[i] else ""
        body.append(f"<tr{attr}>{cells('td', r)}</tr>")
    thead = f"<thead><tr>{cells('th', head)}</tr></thead>" if head is not None else ""
    return f"<table>{thead}<tbody>{''.join(body)}</tbody></table>"


PNG_COMPRESS_LEVEL = 3  # zlib level: a third faster than PIL's default 6, files a few per cent larger


_MATHTEXT_PARSER = []  # the first Agg renderer's math-text parser, shared by all later ones


def figure_pixels(fig, *, dpi: int):
    """``fig`` drawn at ``dpi`` as a PIL RGB image (the figure is opaque: the alpha channel of
    matplotlib's buffer is 255 everywhere and dropped)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    old = fig.dpi
    fig.set_dpi(dpi)
    try:
        # one math-text parser for all figures: each renderer has its own, whose cache dies with it, and
        # parsing the "10^3" of a log axis anew takes 3 ms
        renderer = canvas.get_renderer()
        if not _MATHTEXT_PARSER:
            _MATHTEXT_PARSER.append(renderer.mathtext_parser)
        renderer.mathtext_parser = _MATHTEXT_PARSER[0]
        canvas.draw()
        width, height = canvas.get_width_height(physical=True)
        return Image.frombytes("RGB", (width, height), canvas.buffer_rgba(), "raw", "RGBX")
    finally:
        fig.set_dpi(old)


def png_base64(image, *, dpi: int) -> str:
    """A PIL image as a base64 PNG (with its resolution, no other metadata)."""
    buf = io.BytesIO()
    image.save(buf, format="png", compress_level=PNG_COMPRESS_LEVEL, dpi=(dpi, dpi))
    return base64.b64encode(buf.getvalue()).decode("ascii")


def img(fig, alt: str, caption: str, *, dpi: int) -> str:
    """``fig`` as an embedded PNG with its caption (HTML, already escaped)."""
    b64 = png_base64(figure_pixels(fig, dpi=dpi), dpi=dpi)
    return (f'<figure><img alt="{escape(alt)}" src="data:image/png;base64,{b64}">'
            f"<figcaption>{caption}</figcaption></figure>")


def worst(values, pick=max) -> float:
    """``pick`` (max or min) of the values that are numbers (not NaN); NaN when none is."""
    vals = [v for v in values if v is not None and not math.isnan(v)]
    return pick(vals) if vals else math.nan


def smallest_magnitude(values) -> float:
    """The value of smallest magnitude (the worst margin in python-control's sense); NaN when none is a
    number."""
    return worst(values, lambda vals: min(vals, key=abs))
