"""The fleet's self-contained HTML report, ``DIR/report.html`` (:mod:`frdsynth.fleet`).

Built from the fleet directory's own files (``summary.json``, ``results.csv``, ``clusters.json``,
``fleet.json``), so ``render_fleet_report(DIR)`` rebuilds it at any time. Sections: the strategies'
figures (a table), the failures (each design not verified with its reason, the units not served), the
distribution of 3 sigma per strategy (histogram and empirical CDF), performance
against the number of designs, the clusters (sizes, medoids, design members) and a 2-D embedding of the
distances (classical MDS) coloured by cluster. The page uses the design report's style sheet and
building blocks (:mod:`frdsynth.report.markup`): inline CSS, figures as base64 PNG, no scripts.
"""

from __future__ import annotations

import json
from datetime import UTC, datetime
from html import escape
from pathlib import Path

import numpy as np

from .. import __version__
from ..errors import ValidationError
from ..fleet import results as R
from ..io.files import atomic_write_text
from ..record import load_record
from .markup import CSS, fmt, img, status, table

MIN_FONT_PT = 9.0


def _load(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ValidationError(f"{path}: missing (written by 'frdsynth fleet' or 'frdsynth hdd fleet')") from None
    except (OSError, ValueError) as exc:
        raise ValidationError(f"{path}: cannot read ({exc})") from None


def _figure(size=(8.0, 4.5)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _scores(rows: list[dict]) -> dict[str, np.ndarray]:
    out: dict[str, list] = {}
    for r in rows:
        out.setdefault(r["strategy"], [])
        if r["three_sigma_pct"] is not None:
            out[r["strategy"]].append(r["three_sigma_pct"])
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def fig_distributions(scores: dict[str, np.ndarray], *, xlabel: str):
    """Histogram (left) and empirical CDF (right) of the score per strategy."""
    fig = _figure((9.0, 4.0))
    ax1, ax2 = fig.subplots(1, 2)
    values = [v for v in scores.values() if v.size]
    if values:
        allv = np.concatenate(values)
        lo, hi = float(allv.min()), float(allv.max())
        bins = np.linspace(lo, hi if hi > lo else lo + 1e-9, 31)
        for i, (name, v) in enumerate(scores.items()):
            if not v.size:
                continue
            ax1.hist(v, bins=bins, histtype="step", lw=1.4, color=f"C{i % 10}", label=name)
            x = np.sort(v)
            ax2.step(x, np.arange(1, x.size + 1) / x.size, where="post", color=f"C{i % 10}", lw=1.4, label=name)
    ax1.set_xlabel(xlabel)
    ax1.set_ylabel("units")
    ax2.set_xlabel(xlabel)
    ax2.set_ylabel("fraction of units ≤ x")
    ax2.set_ylim(0, 1.02)
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=MIN_FONT_PT + 1)
    ax1.set_title("histogram", fontsize=MIN_FONT_PT + 2)
    ax2.set_title("empirical CDF", fontsize=MIN_FONT_PT + 2)
    if values:
        ax2.legend(fontsize=MIN_FONT_PT, loc="lower right")
    return fig


def fig_tradeoff(strategies: list[dict], *, ylabel: str):
    """Mean, 95th percentile and worst score against the number of designs (log axis)."""
    from matplotlib.ticker import NullLocator

    fig = _figure((7.0, 4.0))
    ax = fig.subplots()
    s = sorted((x for x in strategies if x["designs"]), key=lambda x: x["designs"])
    n = [x["designs"] for x in s]
    for key, label, style in (("mean_three_sigma_pct", "mean", "o-"), ("p95_three_sigma_pct", "95th percentile", "s--"),
                              ("worst_three_sigma_pct", "worst", "^:")):
        y = [np.nan if x[key] is None else x[key] for x in s]
        ax.plot(n, y, style, label=label)
    if n and max(n) > 1:
        ax.set_xscale("log")
    # one tick per strategy, labelled with its number of designs and its name
    ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xticks(n, [f"{x['designs']}\n{x['name']}" for x in s], fontsize=MIN_FONT_PT)
    ax.set_xlabel("number of designs (strategy)")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=MIN_FONT_PT)
    return fig


def fig_cluster_sizes(strategies: list[dict]):
    """Cluster sizes of each clustering, largest first."""
    fig = _figure((7.0, 0.9 + 0.45 * max(1, len(strategies))))
    ax = fig.subplots()
    for i, c in enumerate(strategies):
        sizes = sorted(c["sizes"], reverse=True)
        left = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        ax.barh([i] * len(sizes), sizes, left=left, color=[f"C{j % 10}" for j in range(len(sizes))],
                edgecolor="white", height=0.7)
    ax.set_yticks(range(len(strategies)), [c["name"] for c in strategies])
    ax.invert_yaxis()
    ax.set_xlabel("units (each segment one cluster, largest first)")
    return fig


def fig_embedding(xy: np.ndarray, clustering: dict | None):
    """The units in the plane of the distances' classical MDS, coloured by cluster, medoids marked."""
    fig = _figure((6.5, 5.0))
    ax = fig.subplots()
    if clustering is None:
        ax.plot(xy[:, 0], xy[:, 1], "o", ms=4)
    else:
        labels = np.asarray(clustering["labels"])
        for g in range(clustering["clusters"]):
            sel = labels == g
            ax.plot(xy[sel, 0], xy[sel, 1], "o", ms=4, color=f"C{g % 10}", alpha=0.8)
        med = np.asarray(clustering["medoids"])
        for g, m in enumerate(med):
            ax.plot(xy[m, 0], xy[m, 1], "*", ms=13, color=f"C{g % 10}", mec="k", label="medoids" if g == 0 else None)
        ax.legend(fontsize=MIN_FONT_PT)
        ax.set_title(f"coloured by {clustering['name']}", fontsize=MIN_FONT_PT + 2)
    ax.set_xlabel("MDS coordinate 1 (distance units)")
    ax.set_ylabel("MDS coordinate 2")
    ax.grid(True, alpha=0.3)
    ax.set_aspect("equal", adjustable="datalim")
    return fig


def render_fleet_report(out_dir, *, dpi: int = 100, now: datetime | None = None) -> Path:
    """Write ``out_dir/report.html`` for the fleet in ``out_dir`` and return its path.

    Raises
    ------
    ValidationError : a missing or malformed fleet file (the message names it).
    """
    out = Path(out_dir)
    summary = _load(out / R.SUMMARY)
    clusters = _load(out / "clusters.json")
    manifest = _load(out / "fleet.json")
    try:
        rows = R.read_results_csv(out / R.RESULTS_CSV)
    except (OSError, KeyError, ValueError) as exc:
        raise ValidationError(f"{out / R.RESULTS_CSV}: cannot read ({exc})") from None
    hdd = manifest.get("kind") == "hdd"
    xlabel = "3σ(y_c) [% Tp]" if hdd else "objective 3σ [% of unattenuated]"
    strategies = summary["strategies"]
    ids = clusters["units"]
    xy = np.asarray(clusters["embedding"], dtype=float).reshape(-1, 2)
    cl = clusters["strategies"]
    sections = [("strategies", "Strategies", _strategies_table(summary, hdd))]
    if any(s["failures"] or s["unserved"] for s in strategies):
        sections.append(("failures", "Failures", _failures(summary)))
    sections += [
        ("distribution", "Distribution of 3σ per strategy",
         img(fig_distributions(_scores(rows), xlabel=xlabel), "histogram and ECDF of the score",
             f"{escape(xlabel)} of every unit scored, per strategy (units whose design is not verified or whose "
             "loop is unstable are not scored and not shown; the table counts them).", dpi=dpi)),
        ("tradeoff", "Performance against the number of designs",
         img(fig_tradeoff(strategies, ylabel=xlabel), "score against designs",
             "Mean, 95th percentile and worst of the units' score per strategy, against how many controllers "
             "it designs (a gap in a curve: a strategy with units not scored).", dpi=dpi)),
    ]
    if cl:
        pick = max(cl, key=lambda c: c["clusters"] if c["clusters"] <= 10 else 0) if any(
            c["clusters"] <= 10 for c in cl) else cl[0]
        sections.append(("clusters", "Clusters", _clusters_html(out, cl, ids, dpi=dpi)))
        sections.append(("embedding", "2-D embedding of the distances",
                         img(fig_embedding(xy, pick), "embedding of the units",
                             f"Classical multidimensional scaling of the matrix of {_distance_words(clusters)}, "
                             f"coloured by the clusters of {escape(pick['name'])}; stars: medoids.", dpi=dpi)))
    elif len(ids) > 1:
        sections.append(("embedding", "2-D embedding of the distances",
                         img(fig_embedding(xy, None), "embedding of the units",
                             f"Classical multidimensional scaling of the matrix of {_distance_words(clusters)}.",
                             dpi=dpi)))
    nav = "".join(f'<a href="#{sid}">{escape(title)}</a>' for sid, title, _ in sections)
    body = "".join(f'<section id="{sid}"><h2>{escape(title)}</h2>{html}</section>' for sid, title, html in sections)
    stamp = (now or datetime.now(UTC)).strftime("%Y-%m-%d %H:%M UTC")
    what = "benchmark drives" if hdd else "measured units"
    meta = (f"generated {stamp} by frdsynth {escape(__version__)} · {summary['drives']} {what} · scheduler "
            f"<code>{escape(str(summary['scheduler']))}</code> · fleet directory <code>{escape(str(out))}</code>")
    page = ("<!DOCTYPE html>\n<html lang=en><head><meta charset=utf-8>"
            f"<title>frdsynth fleet report: {summary['drives']} {what}</title><style>{CSS}</style></head><body>"
            f"<h1>frdsynth fleet report: {summary['drives']} {what}</h1><p class=meta>{meta}</p>"
            f"{_banner(summary)}<nav>{nav}</nav>{body}</body></html>\n")
    path = out / R.REPORT
    atomic_write_text(path, page)
    return path


def _distance_words(clusters: dict) -> str:
    """``the chordal distances (chordal distance (...), 100-25200 Hz, 220 points)`` from clusters.json."""
    d = clusters.get("distance") or {}
    band = d.get("band_hz") or []
    where = f", {fmt(band[0], 'hz')}-{fmt(band[1], 'hz')} Hz" if len(band) == 2 else ""
    return (f"the {escape(str(d.get('name', '')))} distances ({escape(str(d.get('title', '')))}{where}, "
            f"{fmt(d.get('grid_points'), 'd')} grid points)")


def _banner(summary: dict) -> str:
    bad = [s["name"] for s in summary["strategies"] if s.get("status") != "passed"]
    if not bad:
        return ('<div class="banner ok">Every strategy\'s designs are verified and every unit is served: proven '
                "stable with its controller (and its table converging).</div>")
    return (f'<div class="banner bad">NOT ALL SERVED: {escape(", ".join(bad))}: a design is not verified, or a '
            "unit is not proven stable with its controller or its table diverges (see Failures).</div>")


def _failures(summary: dict) -> str:
    """Each design that is not verified with its one-line reason; the units not served per strategy."""
    rows = [[escape(s["name"]), escape(f["design"].split("/", 1)[-1]), status(f["status"]), escape(f["reason"])]
            for s in summary["strategies"] for f in s["failures"]]
    out = table(["strategy", "group", "design", "reason"], rows, left={0, 1, 3}) if rows else ""
    for s in summary["strategies"]:
        if s["unserved"]:
            out += (f"<p><b>{escape(s['name'])}</b>: {len(s['unserved'])} of {summary['drives']} unit(s) not served: "
                    f"{escape(', '.join(s['unserved']))}</p>")
    return out + ("<p class=meta>A design that is not verified (failed a check, could not be decided, or could not "
                  "be computed: error) serves none of its units; a unit of a verified design is not served when it is "
                  "not proven stable with it (both actuators and the PZT failed) or its table diverges. A rerun "
                  "retries designs the solver failed on (all failed ones with --retry-failed).</p>")


def _strategies_table(summary: dict, hdd: bool) -> str:
    head = ["strategy", "clusters", "designs", "mean 3σ", "p95 3σ", "worst 3σ", "all stable", "learning converges",
            "design time [s]", "status"]
    rows = []
    for s in summary["strategies"]:
        ok = '<span class="passed">yes</span>' if s["all_stable"] else '<span class="failed">NO</span>'
        frac = s.get("learning_converges_fraction")
        rows.append([escape(s["name"]) + (" (given controller)" if s.get("kind") == "check" else ""),
                     fmt(s["clusters"], "d"), fmt(s["designs"], "d"), fmt(s["mean_three_sigma_pct"]),
                     fmt(s["p95_three_sigma_pct"]), fmt(s["worst_three_sigma_pct"]), ok,
                     "–" if frac is None else f"{100 * frac:.1f} %", fmt(s["design_time_s"], ".1f"),
                     status(s.get("status", "—"))])
    unit = "% of the track pitch (benchmark simulation on each drive's own model)" if hdd else \
        "% of the unattenuated disturbances' 3σ (the spec's objective on each unit's measured points)"
    return (table(head, rows) + f"<p class=meta>3σ in {unit}; worst is empty when a unit was not scored. "
            "Design time: the sum of the strategy's design tasks (synthesis and verification).</p>")


def _design_of(out: Path, strategy: str, group: int) -> tuple[list, str]:
    """The design members a group's controller was finally designed on and its status, from its record
    (empty and "—" when there is none)."""
    try:
        rec = load_record(out / "designs" / strategy / str(group))
        return list(rec["extensions"]["fleet"]["design_members"]), str(rec["status"])
    except (ValidationError, KeyError, TypeError):
        return [], "—"


def _parts_of(d: Path, label: str) -> list[tuple[str, int, str]]:
    """The parts of a split cluster (:func:`frdsynth.fleet.results.split_parts`) as (name, members, status)."""
    out = []
    for name, sub in R.split_parts(d, label):
        try:
            rec = load_record(sub)
            out.append((name, len(rec["extensions"]["fleet"]["members"]), str(rec["status"])))
        except (ValidationError, KeyError, TypeError):
            out.append((name, 0, "error"))
    return out


def _clusters_html(out: Path, cl: list[dict], ids: list[str], *, dpi: int) -> str:
    parts = [img(fig_cluster_sizes(cl), "cluster sizes", "Cluster sizes of each clustering.", dpi=dpi)]
    for c in cl:
        rows = []
        for g in c["groups"]:
            final, st = _design_of(out, c["name"], g["cluster"])
            first = [ids[i] for i in g["design_members"]]
            added = [x for x in final if x not in first]
            pieces = _parts_of(out / "designs" / c["name"] / str(g["cluster"]), str(g["cluster"]))
            verdict = status({"verified": "passed"}.get(st, st))
            if pieces:  # one controller could not serve the cluster: its parts' designs serve it
                verdict = (f"{verdict}; split into {len(pieces)} parts: "
                           + ", ".join(f"{escape(name)} ({n} members) {status({'verified': 'passed'}.get(p, p))}"
                                       for name, n, p in pieces))
            rows.append([fmt(g["cluster"], "d"), fmt(len(g["members"]), "d"), escape(ids[g["medoid"]]),
                         escape(", ".join(first)) + (f" <b>+ {escape(', '.join(added))}</b>" if added else ""),
                         verdict])
        parts.append(f"<details{' open' if c['clusters'] <= 4 else ''}><summary>{escape(c['name'])}: "
                     f"{c['clusters']} cluster(s), k-medoids loss {fmt(c['loss'], '.4g')}</summary>"
                     + table(["cluster", "size", "medoid", "designed on", "design"], rows, left={2, 3}) + "</details>")
    return "".join(parts) + ("<p class=meta>A cluster's controller is designed on its medoid and the members "
                             "farthest from those already chosen (at most 9; in bold the members added because "
                             "an earlier design broke a check on them), and verified on every member; a cluster one "
                             "controller cannot serve is split in two by k-medoids, again while a part cannot be "
                             "served (at most 3 times), and each part's controller serves its members.</p>")
