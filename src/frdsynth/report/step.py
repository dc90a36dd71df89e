"""The report's closed-loop step response (reference -> output) estimated from the measured FRD, with the
band of the plants' std: the figure and the section (:mod:`frdsynth.step_response` computes it)."""

from __future__ import annotations

from html import escape

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..step_response import DC_FIT_BINS, TAIL, StepResponse
from .data import ReportData
from .layout import axes_title, cycle_color, finish, stacked_axes
from .markup import fmt, img, table

SETTLING_TOLERANCE = 0.02  # the settling time's band around T(DC), a fraction of it
# a settled estimate is flat over the last quarter of the period; one that still moves by more than this
# fraction of T(DC) there holds a part of the response slower than the period, folded into it
UNSETTLED = 0.01
ZOOM_BELOW = 0.2


def fig_step_response(step: StepResponse, plant_names, *, title: str, zoom_s: float | None = None) -> Figure:
    """Each plant's estimated step response (a line) and its band (shaded) over one period, T(DC) dotted;
    with ``zoom_s`` (s), a second panel shows the first ``zoom_s`` seconds, where a fast loop's transient is."""
    spans = [step.t[-1]] + ([zoom_s] if zoom_s is not None else [])
    fig, axes, grid = stacked_axes(len(spans), sharex=False, size=(11.0, 0.9 + 3.6 * len(spans)), top=0.4)
    handles, labels = [], []
    for ax, span in zip(axes, spans):
        for i, name in enumerate(plant_names):
            (line,) = ax.plot(step.t, step.step[i], color=cycle_color(i), lw=1.0)
            if ax is axes[0]:
                handles.append(line)
                labels.append(name)
            if step.band is not None:
                ax.fill_between(step.t, step.band[0, i], step.band[1, i], color=cycle_color(i), alpha=0.25, lw=0)
            ax.axhline(step.dc[i], color=cycle_color(i), ls=":", lw=0.8)
        ax.set_xlim(step.t[0], span)
        ax.set_xlabel("time after the step [s]")
        ax.set_ylabel("output per unit step")
        ax.grid(True, alpha=0.3)
    if zoom_s is not None:
        axes_title(axes[1], f"the first {zoom_s:.3g} s", fontsize=10)
    if step.band is not None:
        handles.append(Patch(color="0.5", alpha=0.4, lw=0))
        labels.append(f"{step.percentiles[0]:g}–{step.percentiles[1]:g} % of {step.draws} draws within the std")
    axes_title(axes[0], title, fontsize=11)
    grid.legend_below(handles, labels, ncol=min(len(labels), 4))
    return finish(fig)


def section(data: ReportData, *, dpi: int) -> str:
    """The section's HTML: why there is no estimate, or the figure, a table per plant and what the
    estimate assumes."""
    step = data.step
    if step is None:
        return f"<p>No step response: {escape(data.step_note)}.</p>"
    names = data.frd.plant_names
    f1 = 1.0 / (step.period * data.frd.Ts)
    dc = ("1: the loop has an integrator (a pole at z = 1 in the plants or the controller)" if step.integrator
          else f"extrapolated from the lowest {DC_FIT_BINS} bins (Re T = a + c ω²)")
    band = (f" Shaded: the {step.percentiles[0]:g}–{step.percentiles[1]:g} % range, at every sample, of the "
            f"step responses of {step.draws} draws of each plant within its std (G + std·(a + jb)/√2, a and b "
            "standard normal, independent per point)." if step.band is not None
            else " The data carry no std: no band.")
    settle = step.settling_time(SETTLING_TOLERANCE)
    # a transient that fills less than a fifth of the period gets a panel of its own
    zoom = 2.0 * float(np.max(settle)) if np.max(settle) < ZOOM_BELOW * step.t[-1] else None
    fig = fig_step_response(step, names, zoom_s=zoom, title=f"closed-loop step response r → y from the FRD (one "
                                                            f"period, N = {step.period} samples)")
    caption = (f"T = L/(1 + L) on the {step.period // 2} measured bins k/(N Ts) ({fmt(f1, 'hz')} Hz apart) is the "
               "DFT of the loop's periodic impulse response; its inverse DFT summed over one period is the step "
               f"response. T at DC (dotted): {dc}.{band}")
    peak, peak_t = step.peak
    tail = step.tail_change
    rows = []
    width = None if step.band is None else step.band[1] - step.band[0]
    for i, name in enumerate(names):
        widest = "—"
        if width is not None:
            k = int(np.argmax(width[i]))
            widest = f"{fmt(width[i, k], '.3g')} @ {fmt(step.t[k], '.3g')}"
        rows.append([escape(name), fmt(step.dc[i], ".4f"), f"{fmt(peak[i], '.4f')} @ {fmt(peak_t[i], '.3g')}",
                     fmt(100 * (peak[i] / step.dc[i] - 1), ".1f"), fmt(settle[i], ".3g"), fmt(tail[i], ".2e"), widest])
    out = [img(fig, "closed-loop step response", escape(caption), dpi=dpi),
           table(["plant", "T(DC)", "peak [@ s]", "overshoot [%]", f"settled to ±{SETTLING_TOLERANCE:.0%} of T(DC) [s]",
                  f"change over the last {TAIL:.0%} of the period", "widest band [@ s]"], rows, left=1)]
    unsettled = [n for n, c, d in zip(names, tail, step.dc) if abs(c) > UNSETTLED * abs(d)]
    if unsettled:
        out.append(f'<div class="banner warn">Over the last {TAIL:.0%} of the period the estimate still moves (by '
                   f"more than {UNSETTLED:.0%} of T(DC)) for {escape(', '.join(unsettled))}: the loop has not settled "
                   f"within one period ({fmt(step.period * data.frd.Ts, '.4g')} s), so a part of its response slower "
                   "than the period is folded into it and the estimate is not its step response (it ends at T(DC) "
                   "by construction). A longer period (lower first bin) would show the slow part.</div>")
    status = data.inputs.status
    out.append("<p class=meta>The estimate is the step response of the loop when it is stable and settles within "
               "one period (the part of the impulse response beyond N samples is folded into the period); it uses "
               "the measured points only, nothing between or below them."
               + (f" This design is {escape(status)}: see Verification before reading it." if status != "verified"
                  else "") + "</p>")
    return "".join(out)
