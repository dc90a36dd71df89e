"""The plants beyond the measured band: models of what the data do not show, for the design to constrain and
the verification to look at, never to be counted as measured evidence.

The specification's weights and the controller are known at every frequency; only the plants are not. A
design that meets its bounds on the measured points alone may exploit the bands beyond them (an integrator
cancelled by a zero below the first bin: |W S| far above 1 there; a controller pole drifting to z = -1
between the last bin and Nyquist). :func:`extrapolate` models the plants there:

* **below** the lowest measured frequency f_low: per plant and channel, the low-order model that decided
  the pole count at z = 1 (:mod:`.poles`), c (1 + a_z s) / (s^r (1 + a_p s)) fitted to the lowest decade
  of the data (or the lowest 4x), on ``BELOW_DECADES`` decades under f_low. Its uncertainty (one std, a
  relative disk) is its root-mean-square relative misfit over the fitted points, at least
  ``BELOW_REL_FLOOR``. (Not the quadratic expansion of G~ that the winding-number check fits to the lowest
  points, ``maps.Evaluator``: that one only needs the phase; on the lab example, whose corner lies at the
  first bin, its DC gain is 55 % low, the fit's within 1 %.) No model: the data cannot tell the pole
  count, and nothing below them is modelled.
* **above** the highest measured frequency, when it is below Nyquist: the plant taken as negligible, as the
  winding-number check takes it (:mod:`.winding`, which accepts that only when the loop gain at the top of
  the data is below -20 dB), with a disk of the largest |G| among the ``ABOVE_REFERENCE`` highest points
  (one std); ``ABOVE_POINTS`` points up to Nyquist, Nyquist included (the real point whose sign decides
  the winding number's parity).

What no model can know: a corner or a resonance of the plants beyond the data. The check's words say that
a level there is the extrapolation's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..frd import FRD
from .poles import PoleEstimate

BELOW_DECADES = 3  # down to f_low / 1000: a cancelled integrator shows there whatever its zero (README)
BELOW_PER_DECADE = 20  # points of the verification's grid below the data (smooth models: no peak between)
BELOW_DESIGN_STRIDE = 4  # the design takes every 4th of them (the refinement adds the others it needs)
BELOW_REL_FLOOR = 0.01
ABOVE_POINTS = 4
ABOVE_REFERENCE = 5


@dataclass(frozen=True)
class Extrapolation:
    """The plants of an FRD beyond its measured band (module docstring).

    ``models`` (plants, channels, 3): (c, a_z, a_p) of each plant's low-frequency model and ``counts`` its
    pole count per channel, None when the data cannot tell the count (then nothing below is modelled);
    ``rel_std`` (plants, channels): the models' relative uncertainty; ``top_gain`` (plants, channels): the
    largest |G| of the highest measured points, the disk above them.
    """

    omega_low: float
    omega_high: float
    Ts: float
    plant_names: tuple[str, ...]
    channel_names: tuple[str, ...]
    counts: tuple[int, ...] | None
    models: np.ndarray | None
    rel_std: np.ndarray | None
    top_gain: np.ndarray

    @property
    def f_low_hz(self) -> float:
        return self.omega_low / (2 * np.pi)

    @property
    def has_below(self) -> bool:
        return self.models is not None

    def below_omega(self, *, stride: int = 1) -> np.ndarray:
        """The grid below the data, rad/s: ``BELOW_PER_DECADE`` log-spaced points a decade over
        ``BELOW_DECADES`` decades up to (not including) the lowest measured frequency; every ``stride``-th
        of them, the lowest included. Empty without a model."""
        if not self.has_below:
            return np.zeros(0)
        n = BELOW_DECADES * BELOW_PER_DECADE
        return np.geomspace(self.omega_low / 10**BELOW_DECADES, self.omega_low, n + 1)[:-1][::stride]

    def above_omega(self) -> np.ndarray:
        """``ABOVE_POINTS`` points from the highest measured frequency (excluded) to Nyquist (included), rad/s;
        empty when the data reach Nyquist."""
        nyq = np.pi / self.Ts
        if self.omega_high >= nyq * (1 - 1e-9):
            return np.zeros(0)
        return np.linspace(self.omega_high, nyq, ABOVE_POINTS + 1)[1:]

    def frd(self, omega: np.ndarray) -> FRD:
        """The modelled plants at ``omega`` (rad/s, increasing, none inside the measured band), every point
        flagged extrapolated, with the models' std."""
        omega = np.asarray(omega, dtype=float)
        below = omega < self.omega_low
        if np.any(~below & (omega <= self.omega_high)) or (np.any(below) and not self.has_below):
            raise ValueError("the extrapolation holds below the data (with a model) and above them only")
        shape = (len(self.plant_names), len(self.channel_names), omega.size)
        resp = np.zeros(shape, complex)
        std = np.broadcast_to(self.top_gain[..., None], shape).copy()
        if below.any():
            s = 1j * omega[below]
            c, az, ap = (self.models[..., i, None] for i in range(3))
            r = np.asarray(self.counts)[None, :, None]
            resp[..., below] = c * (1 + az * s) / (s**r * (1 + ap * s))
            std[..., below] = self.rel_std[..., None] * np.abs(resp[..., below])
        return FRD(omega, resp, self.Ts, self.plant_names, self.channel_names, std=std,
                   extrapolated=np.ones(omega.size, bool))

    def words(self) -> str:
        """What the plant below the data is, for a check's detail."""
        if not self.has_below:
            return "no model below the data (the data cannot tell the pole count at z = 1)"
        rel = float(np.max(self.rel_std))
        return (f"the plant extrapolated by the low-order fit of the lowest measured points (the pole-count "
                f"estimate's, c (1 + a_z s)/(s^r (1 + a_p s))), uncertain by {100 * rel:.2g} % (one std), "
                f"not measured")


def extrapolate(frd: FRD, poles: PoleEstimate) -> Extrapolation:
    """The plants of the measured ``frd`` beyond its band (module docstring), from its pole estimate."""
    frd = frd.without_extrapolated()
    counts = [poles.channel(c) for c in frd.channel_names]
    models = rel = None
    if all(c.count is not None and len(c.models) == frd.n_plants for c in counts):
        models = np.array([[c.models[i] for c in counts] for i in range(frd.n_plants)], dtype=float)
        rel = np.maximum(np.array([[c.misfits[i] for c in counts] for i in range(frd.n_plants)]), BELOW_REL_FLOOR)
        if not (np.all(np.isfinite(models)) and np.all(np.isfinite(rel))):
            models = rel = None
    top = np.abs(frd.response[..., -min(ABOVE_REFERENCE, frd.omega.size):]).max(axis=-1)
    return Extrapolation(float(frd.omega[0]), float(frd.omega[-1]), frd.Ts, frd.plant_names, frd.channel_names,
                         None if models is None else tuple(int(c.count) for c in counts), models, rel, top)
