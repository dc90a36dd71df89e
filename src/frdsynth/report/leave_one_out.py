"""The report's "Leave-one-out" section, from the record's ``extensions.leave_one_out``
(:func:`frdsynth.fleet.leave_one_out.leave_one_out`): how often a unit left out of the design passes the
design's checks, and which do not, with the reason."""

from __future__ import annotations

from html import escape

from .markup import fmt, status, table


def section(block: dict, *, dpi: int) -> str:
    """The section's HTML (``dpi`` unused: no figure)."""
    n, k = block["units"], block["passed"]
    cls = "ok" if k == n else "bad"
    out = [f'<div class="banner {cls}">{k} of {n} held-out units pass ({100 * block["fraction_passed"]:.0f} %).</div>',
           f"<p>For each of the {n} units, a design on the other {n - 1} with this design's settings, verified on the "
           "unit left out with the checks of every design: H-infinity bounds on all its measured points and the "
           "winding number with its own pole count at z = 1. A held-out unit passes when its fold's design is "
           f"verified on its own units and every check on the held-out unit passed. {fmt(block['elapsed_s'], '.1f')} s "
           f"on <code>{escape(str(block['scheduler']))}</code>.</p>"]
    rows = [[escape(f["held_out"]), '<span class="passed">yes</span>' if f["passed"] else '<span class="failed">NO</span>',
             status(f["status"]), status({"verified": "passed"}.get(f["design_status"], f["design_status"])),
             escape(f["reason"] or ""), f"<code>{escape(f['controller'] or '—')}</code>"] for f in block["folds"]]
    out.append(table(["held-out unit", "passes", "its checks", "fold's design", "reason", "fold's controller"], rows,
                     left={0, 4, 5}))
    return "".join(out)
