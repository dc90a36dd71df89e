"""The report's "Population" section: the design's controller on drives of a seeded population, from the
record's ``extensions.population`` (:meth:`frdsynth.fleet.check.PopulationCheck.as_dict`): the fractions
stable (both actuators, PZT failed) and with the learning converging, the distribution of the score of
the drives scored, and the worst drives."""

from __future__ import annotations

from html import escape

import numpy as np

from .fleet import fig_distributions
from .markup import fmt, img, table


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _drive_row(c: dict, learning: bool) -> list[str]:
    def stable(ok) -> str:
        return '<span class="passed">stable</span>' if ok else '<span class="failed">UNSTABLE</span>'

    row = [escape(c["drive"]), fmt(c["pole_radius_dsa"], ".6f"), stable(c["stable_dsa"]),
           fmt(c["pole_radius_vcm_only"], ".6f"), stable(c["stable_vcm_only"])]
    if learning:
        conv = c["learning_converges"]
        row += [fmt(c["learning_radius_dsa"], ".4f"), fmt(c["learning_radius_vcm_only"], ".4f"),
                '<span class="passed">converges</span>' if conv else '<span class="failed">DIVERGES</span>']
    return row + [fmt(c["three_sigma_pct"]), fmt(c["max_abs_ycp_nm"])]


def section(block: dict, *, dpi: int) -> str:
    """The section's HTML from the record's ``population`` block."""
    checks = block.get("checks") or []
    learning = block.get("fraction_learning_converges") is not None
    n, scored = block["drives"], block["scored_drives"]
    out = []
    bad = [c for c in checks if not (c["stable_dsa"] and c["stable_vcm_only"]) or c["learning_converges"] is False]
    if bad:
        out.append(f'<div class="banner bad">Not robust on the population: {len(bad)} of {n} drives are unstable '
                   "with both actuators or with the PZT failed" + (", or the learning table diverges" if learning else "")
                   + f" ({escape(', '.join(c['drive'] for c in bad[:10]))}{' ...' if len(bad) > 10 else ''}).</div>")
    out.append(f"<p>The controller on drives <code>drive-0000</code> .. <code>drive-{n - 1:04d}</code> of the "
               f"manufacturing-variation model <code>frdsynth.hdd.population</code> (seed {block['seed']}: "
               f"<code>frdsynth hdd fleet --drives {n} --seed {block['seed']} --controller FILE</code> checks the same "
               f"drives), checked in {fmt(block['elapsed_s'], '.1f')} s: closed-loop eigenvalues of each drive's "
               f"lifted state-space model with both actuators and with the PZT failed on all {n}; "
               + ("the learning table's convergence (the spectral radius of its exact per-revolution map) and " if learning
                  else "") + f"the benchmark's time-domain score on the first {scored} (each costs 10 to 25 times a "
               "drive's eigenvalues). The population check does not change the design's status, which the 9 "
               "cases decide.</p>")
    rows = [["stable, both actuators", _pct(block["fraction_stable_dsa"])],
            ["stable, PZT failed (VCM only)", _pct(block["fraction_stable_vcm_only"])],
            ["stable both ways", _pct(block["fraction_stable"])]]
    if learning:
        rows.append([f"learning converges (both ways), of the first {scored}", _pct(block["fraction_learning_converges"])])
    s = block.get("three_sigma_pct") or {}
    rows += [[f"3σ(y_c) over the {len(s.get('values') or [])} drives scored: mean / p95 / worst [% Tp]",
              f"{fmt(s.get('mean'))} / {fmt(s.get('p95'))} / {fmt(s.get('worst'))}"]]
    out.append(table(["of the drives", "value"], rows))
    values = np.asarray(s.get("values") or [], dtype=float)
    if values.size:
        out.append(img(fig_distributions({"this controller": values}, xlabel="3σ(y_c) [% Tp]"), "population scores",
                       f"3σ(y_c) of the {values.size} drives scored (the first {scored} of seed {block['seed']}; "
                       "an unstable drive or one whose table diverges is not scored).", dpi=dpi))
    by_name = {c["drive"]: c for c in checks}
    shown = list(dict.fromkeys(block.get("worst_by_score", []) + block.get("least_stable", [])
                               + [c["drive"] for c in bad]))
    head = ["drive", "pole radius DSA", "DSA", "pole radius VCM only", "VCM only"]
    if learning:
        head += ["lifted radius DSA", "lifted radius VCM only", "learning"]
    head += ["3σ(y_c) [% Tp]", "max |y_cp| [nm]"]
    out.append("<h3>The worst drives</h3>" + table(head, [_drive_row(by_name[d], learning) for d in shown
                                                         if d in by_name]))
    out.append("<p class=meta>The drives with the largest scores, those closest to instability (largest pole radius "
               "of the two loops) and every unstable or diverging drive. A pole radius below 1: stable; a lifted "
               "radius below 1: the table converges.</p>")
    return "".join(out)
