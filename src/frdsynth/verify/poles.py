"""The number of plant poles at z = 1 (integrators, a rigid body), read from the data itself.

With r poles at z = 1, a plant behaves at the lowest frequencies like c / (j omega)^r: its magnitude falls
by 20 r dB per decade and its phase tends to -90 r degrees (modulo 180: the sign of c is free), whatever
the dynamics above. Per plant and channel the estimate fits, over the lowest measured frequencies (up to
``SPAN`` times the lowest), the log-log slope of |G| and the phase extrapolated linearly in omega to
omega = 0 (a delay or distant dynamics only add a phase linear in omega there). The count is determined
when the slope lies within ``SLOPE_TOL`` of -r, the extrapolated phase within ``PHASE_TOL_DEG`` of
-90 r modulo 180, and every plant agrees; otherwise the data cannot tell, and the estimate says why.

P = Y + sum_j G_j X_j has the poles of every acting channel, so the count of a loop is the largest count
of its channels (the VCM's 2 for the benchmark's dual-stage and VCM-only loops alike).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError
from ..frd import FRD

SPAN = 4.0  # fit over omega_min .. SPAN * omega_min
MIN_POINTS = 3
MIN_RATIO = 2.0  # the fitted points must span at least this frequency ratio
SLOPE_TOL = 0.3  # in units of 20 dB/decade
PHASE_TOL_DEG = 35.0
MAX_COUNT = 4


@dataclass(frozen=True)
class ChannelPoles:
    """The estimate for one channel: ``count`` (None when the data cannot tell), the fitted slope
    (-count ideally, in units of 20 dB/decade) and phase at omega -> 0 (deg) of every plant, and
    ``reason`` when undetermined."""

    channel: str
    count: int | None
    slopes: tuple[float, ...]
    phases_deg: tuple[float, ...]
    points: int
    reason: str = ""

    def describe(self) -> str:
        s = ", ".join(f"{20 * v:.1f}" for v in self.slopes)
        p = ", ".join(f"{v:.0f}" for v in self.phases_deg)
        return f"{self.channel}: slope {s} dB/decade, phase {p} deg over the lowest {self.points} points"


@dataclass(frozen=True)
class PoleEstimate:
    """Estimated poles at z = 1 of every channel of an FRD; :meth:`count` of a set of acting channels."""

    channels: tuple[ChannelPoles, ...]
    f_low_hz: float

    def channel(self, name: str) -> ChannelPoles:
        for c in self.channels:
            if c.channel == name:
                return c
        raise ValidationError(f"no channel {name!r} in the pole estimate")

    def count(self, channels=None) -> int | None:
        """The loop's count with ``channels`` acting (default all): the largest channel count, None if
        any of them is undetermined."""
        sel = [c for c in self.channels if channels is None or c.channel in channels]
        if any(c.count is None for c in sel):
            return None
        return max((c.count for c in sel), default=0)

    def reason(self, channels=None) -> str:
        sel = [c for c in self.channels if (channels is None or c.channel in channels) and c.count is None]
        return "; ".join(f"{c.channel}: {c.reason}" for c in sel)

    def describe(self, channels=None) -> str:
        return "; ".join(c.describe() for c in self.channels if channels is None or c.channel in channels)

    def as_dict(self) -> dict:
        return {
            "f_low_hz": self.f_low_hz,
            "channels": [{"channel": c.channel, "count": c.count, "slope_db_per_decade": [20 * s for s in c.slopes],
                          "phase_at_dc_deg": list(c.phases_deg), "points": c.points, "reason": c.reason}
                         for c in self.channels],
        }


def _fit(omega: np.ndarray, G: np.ndarray) -> tuple[float, float]:
    """(log-log slope of |G|, phase in deg extrapolated to omega = 0) over the given points."""
    lw = np.log10(omega)
    slope = float(np.polyfit(lw, np.log10(np.abs(G)), 1)[0])
    phase = np.unwrap(np.angle(G))
    phase0 = float(np.polyfit(omega, phase, 1)[1]) if omega.size > 2 else float(phase[0])
    return slope, float(np.degrees(phase0))


def _channel(frd: FRD, j: int, idx: np.ndarray) -> ChannelPoles:
    name = frd.channel_names[j]
    om = frd.omega[idx]
    if idx.size < MIN_POINTS or om[-1] < MIN_RATIO * om[0]:
        return ChannelPoles(name, None, (), (), int(idx.size),
                            f"too few low-frequency points to tell ({idx.size} between "
                            f"{frd.freq_hz[0]:.3g} and {SPAN * frd.freq_hz[0]:.3g} Hz; need {MIN_POINTS} spanning "
                            f"a factor {MIN_RATIO:g})")
    G = frd.response[:, j, idx]
    if np.any(G == 0):
        return ChannelPoles(name, None, (), (), int(idx.size), "the response is zero at the lowest frequencies")
    fits = [_fit(om, G[i]) for i in range(frd.n_plants)]
    slopes = tuple(f[0] for f in fits)
    phases = tuple(f[1] for f in fits)
    counts = []
    for i, (s, ph) in enumerate(fits):
        r = int(round(-s))
        if not (0 <= r <= MAX_COUNT) or abs(-s - r) > SLOPE_TOL:
            return ChannelPoles(name, None, slopes, phases, int(idx.size),
                                f"{frd.plant_names[i]}: low-frequency slope {20 * s:.1f} dB/decade lies between "
                                f"the slopes of whole numbers of poles at z = 1")
        off = (ph + 90.0 * r + 90.0) % 180.0 - 90.0
        if abs(off) > PHASE_TOL_DEG:
            return ChannelPoles(name, None, slopes, phases, int(idx.size),
                                f"{frd.plant_names[i]}: slope {20 * s:.1f} dB/decade says {r} but the phase "
                                f"{ph:.0f} deg at low frequency does not (expected {-90 * r} deg modulo 180)")
        counts.append(r)
    if len(set(counts)) > 1:
        return ChannelPoles(name, None, slopes, phases, int(idx.size),
                            "the plants disagree: " + ", ".join(f"{p} {c}" for p, c in zip(frd.plant_names, counts)))
    return ChannelPoles(name, counts[0], slopes, phases, int(idx.size))


def estimate_poles_at_one(frd: FRD) -> PoleEstimate:
    """Estimate the plant poles at z = 1 of every channel of ``frd`` from its lowest frequencies."""
    idx = np.flatnonzero(frd.omega <= SPAN * frd.omega[0] * (1 + 1e-12))
    return PoleEstimate(tuple(_channel(frd, j, idx) for j in range(frd.n_channels)), float(frd.freq_hz[0]))


def check_declared(declared: int, estimate: PoleEstimate, *, channels=None) -> None:
    """Raise a one-line ``ValidationError`` when the data determine a pole count at z = 1 that differs
    from the ``declared`` one (the spec's ``poles_at_one``)."""
    found = estimate.count(channels)
    if found is not None and found != declared:
        raise ValidationError(
            f"poles_at_one = {declared} is declared, but the data show {found} pole(s) at z = 1 "
            f"({estimate.describe(channels)}): set poles_at_one = {found}"
        )
