"""The H-infinity bounds below the lowest measured frequency, on the plant extrapolated there.

The weights and the controller are known at every frequency; below the data the plant is the low-order fit
of :mod:`.extrapolation`. Every bound ||W M|| < 1 whose weight is known off the measured grid is evaluated
on the extrapolation's grid (``BELOW_DECADES`` decades under the lowest measured frequency), for every
plant within k std of the extrapolation (its disks, k the specification's ``uncertainty_sigma``, 2 by
default). A level reached there is the extrapolation's, not a measurement's, so it never makes a check
pass; it amends a check of the measured points (:func:`BelowData.judge`):

* holds (below 1): the check keeps its status; its detail says how far down the bound holds on the
  extrapolated plant, as extra evidence;
* breaks (1 or more): a passed check becomes ``unverified`` ("not confirmed below the data"), or
  ``failed`` when the break does not hang on the extrapolation: when |W M| stays above 1 for every plant
  whose gain lies within a factor ``GAIN_DOUBT`` (20 dB) of the extrapolated one at any phase
  (:func:`certain_level`). That is what a controller whose integrator is all but cancelled by a zero
  shows: |S| tends to 1/(1 + |G K|), finite, while an integral weight asks |S| -> 0; no plant short of
  20 dB more gain below its lowest measured decade meets the bound there.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..formatting import hz, hz_band
from ..frd import FRD
from ..maps import Evaluator
from ..parametrization import Parametrization
from ..spec import HinfConstraint, Spec
from .checks import Check, CheckStatus
from .extrapolation import BELOW_DECADES, Extrapolation

GAIN_DOUBT = 10.0


def certain_level(ev: Evaluator, theta: np.ndarray, c: HinfConstraint) -> np.ndarray:
    """(l, N) a lower bound of |W M| over every plant whose |G~_j| lies within a factor ``GAIN_DOUBT`` of
    ``ev``'s at each point, at any phase: the numerator at its smallest and P~ at its largest over those
    plants (|Y + sum_j g_j X_j| <= |Y| + sum_j |g_j| |X_j|). For S and U the numerator does not depend on G;
    for T, Y_j and L it is smallest at the smallest gain of its own channel (and T of several channels
    can vanish: no bound)."""
    A = ev.subset(c.actuators)
    Y, X = ev.polys_at(theta)
    W = c.weight.magnitude(ev.frd.omega)[None]
    g = np.abs(ev.Gt)  # (l, n, N)
    dY = np.broadcast_to(np.abs(ev.delta * Y)[None], (ev.l, ev.N))
    own: tuple[int, ...] = ()
    if c.map == "S":
        num = dY
    elif c.map == "U":
        num = np.broadcast_to(np.abs(ev.delta * X[ev.frd.channel_index(c.channel)])[None], (ev.l, ev.N))
    elif c.map == "T" and len(A) != 1:
        return np.zeros((ev.l, ev.N))
    else:
        j = A[0] if c.map == "T" else ev.frd.channel_index(c.channel)
        if c.map == "Y" and j not in A:
            return np.zeros((ev.l, ev.N))
        own = (j,)
        num = g[:, j] * np.abs(X[j])[None] / GAIN_DOUBT
    den = dY.copy()
    for k in () if c.map == "L" else A:
        den = den + (1 / GAIN_DOUBT if k in own else GAIN_DOUBT) * g[:, k] * np.abs(X[k])[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.where(den > 0, W * num / np.where(den > 0, den, 1.0), np.inf)
    if c.plants is not None:
        mask = np.zeros(ev.l, bool)
        mask[list(c.plants)] = True
        out = np.where(mask[:, None], out, 0.0)
    return out


@dataclass(frozen=True)
class BelowLevel:
    """One bound below the data: the largest |W M| within the extrapolation's disks (``level``) at
    ``freq_hz`` for ``plant``, the largest certain level (:func:`certain_level`), and the band (Hz)."""

    level: float
    freq_hz: float
    plant: str
    certain: float
    band_hz: tuple[float, float]
    points: int

    def evidence(self, words: str) -> dict:
        return {"band_hz": list(self.band_hz), "points": self.points, "plant_model": words,
                "max_level": self.level, "max_level_hz": self.freq_hz, "plant": self.plant,
                "certain_level": self.certain, "gain_doubt_db": 20 * np.log10(GAIN_DOUBT)}


class BelowData:
    """The bounds of a specification below the lowest measured frequency (module docstring), on the
    extrapolation ``ext`` (which must have a model there)."""

    def __init__(self, ext: Extrapolation, spec: Spec, param: Parametrization):
        self.ext = ext
        # a weight given at measured points only (Weight.points), or sampled on a grid, is unknown here
        self.constraints = {c.name: c for c in spec.hinf if c.weight.kind not in ("points", "frd") and c.map != "L"}
        frd: FRD = ext.frd(ext.below_omega())
        self.ev = Evaluator(frd, replace(spec, hinf=tuple(self.constraints.values()), hinf_objective=(), objective=(),
                                         h2=()), param, {})

    @classmethod
    def of(cls, ext: Extrapolation, spec: Spec, param: Parametrization) -> "BelowData | None":
        """None when nothing below the data is modelled or no bound applies there."""
        if not ext.has_below or not any(c.weight.kind not in ("points", "frd") and c.map != "L" for c in spec.hinf):
            return None
        return cls(ext, spec, param)

    def level(self, theta: np.ndarray, name: str) -> BelowLevel | None:
        c = self.constraints.get(name)
        if c is None:
            return None
        ev = self.ev
        M = ev.level(theta, c)
        i, k = np.unravel_index(np.argmax(M), M.shape)
        f = ev.frd.freq_hz
        return BelowLevel(float(M[i, k]), float(f[k]), ev.frd.plant_names[i],
                          float(certain_level(ev, theta, c).max()), (float(f[0]), float(f[-1])), int(f.size))

    def judge(self, check: Check, theta: np.ndarray) -> Check:
        """``check`` (of the measured points) amended by its bound below the data (module docstring)."""
        b = self.level(theta, check.constraint)
        if b is None:
            return check
        words = self.ext.words()
        k = self.ev.k_sigma
        evidence = {**check.evidence, "below_data": b.evidence(words)}
        where = (f"below the data ({hz_band(*b.band_hz)}, {BELOW_DECADES} decades under the lowest measured "
                 f"frequency; {words}")
        if b.level < 1.0:
            detail = (f"{check.detail}; holds on the extrapolated plant down to {hz(b.band_hz[0])} Hz (at most "
                      f"{b.level:.4g} within {k:g} std of it; {words})")
            return replace(check, detail=detail, evidence=evidence)
        level = f"{b.level:.4g}" if np.isfinite(b.level) else "infinity (a disk reaches P~ = 0)"
        detail = f"{check.detail}; but {where}) |W M| reaches {level} at {hz(b.freq_hz)} Hz ({b.plant})"
        status = check.status
        if b.certain >= 1.0:
            status = CheckStatus.FAILED
            detail += (f", and stays at {b.certain:.4g} or more for every plant whose gain there lies within "
                       f"{20 * np.log10(GAIN_DOUBT):.0f} dB of the extrapolation, at any phase: the bound fails "
                       "below the data (the controller's low-frequency gain falls short of what the weight asks "
                       "for, e.g. an integrator cancelled by a zero)")
        else:
            if status is CheckStatus.PASSED:
                status = CheckStatus.UNVERIFIED
            detail += ": the bound is not confirmed below the data"
        return replace(check, status=status, detail=detail, evidence=evidence)
