"""Control-relevant distances between the units of a fleet, from their frequency responses on the grid.

A unit's response at one frequency is the row g = (G_1, ..., G_m) of its channels (MISO, one output).
The distance of two units is the maximum over the grid points in the control band of a pointwise
distance, of one of two kinds:

``"chordal"`` (default): the chordal distance of the two plants, the pointwise quantity of
Vinnicombe's nu-gap,

    kappa(a, b)^2 = (|g_a - g_b|^2 + |g_a|^2 |g_b|^2 - |g_a g_b^H|^2) / ((1 + |g_a|^2) (1 + |g_b|^2))
                  = (|g_a - g_b|^2 + sum_{i<j} |G_a,i G_b,j - G_a,j G_b,i|^2) / ((1 + |g_a|^2) (1 + |g_b|^2)),

the sine of the largest angle between the two plants' graphs {(u, g u)}; for one channel it is
|G_a - G_b| / (sqrt(1 + |G_a|^2) sqrt(1 + |G_b|^2)). It lies in [0, 1], weighs most the frequencies where
|g| is near 1 (the crossover, in the benchmark's units: |G_vcm| = 1 near 1 kHz, the PZT's DC gain is 1) and
little those where the plant is far below or above it. Taken over all frequencies (and with the nu-gap's
winding condition), a controller with stability margin b(P_a, K) greater than it stabilises P_b; the
band keeps the part a design acts on. It depends on the units of the channels: ``scale`` multiplies each
channel's response first (e.g. to put another plant's crossover at |g| = 1).

``"relative"``: the largest relative difference over the channels, |G_a,j - G_b,j| / max(|G_a,j|, |G_b,j|),
the smaller of the two multiplicative errors |G_b/G_a - 1| and |G_a/G_b - 1|, in [0, 2] and invariant under
any scaling; G_b = (1 + eps) G_a (eps > 0) gives eps / (1 + eps). Where both responses vanish the term is 0.
On lightly damped plants it saturates (near 1 and above) as soon as a resonance or antiresonance in the
band moves by more than its width.

Both kinds are metrics on the responses over the band (symmetric, zero for equal responses, triangle
inequality: the chordal distance is the gap between subspaces, |x - y| / max(|x|, |y|) is a metric on the
complex numbers, and a maximum of metrics is one); units with equal responses on the band's grid points are
at distance 0.
"""

from __future__ import annotations

import numpy as np

from ..errors import ValidationError
from ..frd import FRD

DEFAULT_BAND_HZ = (100.0, 10000.0)
KINDS = ("chordal", "relative")
TITLES = {"chordal": "chordal distance (the pointwise quantity of the nu-gap), largest over the band",
          "relative": "largest relative response difference over the band"}
_TILE_ELEMENTS = 1 << 16  # pairs x values per tile: small temporaries that stay in cache


class _Units:
    """The units' in-band responses ``x`` (units, channels, points) and the magnitudes the tiles need."""

    def __init__(self, frd: FRD, band_hz, scale) -> None:
        if not isinstance(frd, FRD):
            raise ValidationError("distance needs an frdsynth FRD")
        try:
            lo, hi = (float(b) for b in band_hz)
        except (TypeError, ValueError):
            raise ValidationError(f"band_hz must be two frequencies in Hz (got {band_hz!r})") from None
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
            raise ValidationError(f"band_hz must satisfy 0 <= low < high (got {lo:g}, {hi:g})")
        f = frd.freq_hz
        keep = (f >= lo) & (f <= hi)
        if not keep.any():
            raise ValidationError(
                f"no frequency of the data lies in the band {lo:g}-{hi:g} Hz (data: {f[0]:g}-{f[-1]:g} Hz)")
        x = frd.response[:, :, keep]
        if scale is not None:
            s = np.asarray(scale, dtype=float).ravel()
            if s.shape != (frd.n_channels,) or not np.all(np.isfinite(s) & (s > 0)):
                raise ValidationError(f"scale must be {frd.n_channels} positive numbers, one per channel")
            x = x * s[None, :, None]
        self.x = np.ascontiguousarray(x)
        self.mag2 = x.real**2 + x.imag**2  # (units, channels, points)
        self.g2 = self.mag2.sum(axis=1)  # |g|^2, (units, points)
        self.w = 1.0 / (1.0 + self.g2)
        self.n = x.shape[0]
        self.size = x.shape[1] * x.shape[2]

    def relative(self, other: _Units, rows: slice, cols: slice) -> np.ndarray:
        """Squared relative distances between units ``rows`` of self and ``cols`` of ``other``."""
        d = self.x[rows, None] - other.x[None, cols]
        num = d.real**2 + d.imag**2
        # the floor only turns 0/0 (both responses zero) into 0
        num /= np.maximum(np.maximum(self.mag2[rows, None], other.mag2[None, cols]), np.finfo(float).tiny)
        return num.max(axis=(2, 3))

    def chordal(self, other: _Units, rows: slice, cols: slice) -> np.ndarray:
        """Squared chordal distances between units ``rows`` of self and ``cols`` of ``other``."""
        a, b = self.x[rows, None], other.x[None, cols]  # (m, 1, C, P), (1, n, C, P)
        num = 0.0
        for j in range(self.x.shape[1]):  # a few channels: (m, n, P) temporaries, not 4-D ones
            d = a[:, :, j] - b[:, :, j]
            num = num + (d.real**2 + d.imag**2)
            # Lagrange's identity: |g_a|^2 |g_b|^2 - |g_a g_b^H|^2 = sum_{i<j} |a_i b_j - a_j b_i|^2, a sum of
            # squares that keeps small distances accurate (and equal responses at exactly 0)
            for i in range(j):
                w = a[:, :, i] * b[:, :, j] - a[:, :, j] * b[:, :, i]
                num = num + (w.real**2 + w.imag**2)
        num *= self.w[rows, None]
        num *= other.w[None, cols]
        return num.max(axis=2)


def _squared(ua: _Units, ub: _Units, kind: str, *, upper: bool = False) -> np.ndarray:
    """Squared distances of all pairs (ua.n, ub.n), tile by tile; ``upper``: only the tiles on and above
    the diagonal (the rest stays 0)."""
    if kind not in KINDS:
        raise ValidationError(f"unknown distance kind {kind!r} ({' or '.join(KINDS)})")
    tile = getattr(ua, kind)
    b = max(1, int(np.sqrt(_TILE_ELEMENTS / ua.size)))
    out = np.zeros((ua.n, ub.n))
    for i in range(0, ua.n, b):
        for j in range(i if upper else 0, ub.n, b):
            out[i:i + b, j:j + b] = tile(ub, slice(i, i + b), slice(j, j + b))
    return out


def distance_matrix(frd: FRD, *, band_hz=DEFAULT_BAND_HZ, kind: str = "chordal", scale=None) -> np.ndarray:
    """Distances between all plants of ``frd`` (module docstring), (plants, plants).

    Parameters
    ----------
    frd : FRD
        ``response[plant, channel, frequency]``; ``omega`` in rad/s.
    band_hz : (low, high)
        The control band in Hz (inclusive); default 100 Hz - 10 kHz. At least one point of the grid must
        lie in it.
    kind : {"chordal", "relative"}
        The pointwise distance.
    scale : (channels,) positive floats, optional
        Factors applied to each channel's response first (matters for "chordal" only).

    Returns
    -------
    (n, n) float ndarray
        Exactly symmetric, zeros on the diagonal. The pairs are computed in small tiles, so the memory
        is a few (n, n) arrays whatever the number of frequencies.
    """
    u = _Units(frd, band_hz, scale)
    D = np.sqrt(np.triu(_squared(u, u, kind, upper=True), 1))
    return D + D.T


def cross_distance(frd_a: FRD, frd_b: FRD, *, band_hz=DEFAULT_BAND_HZ, kind: str = "chordal",
                   scale=None) -> np.ndarray:
    """Distances from every plant of ``frd_a`` to every plant of ``frd_b``, (plants_a, plants_b), e.g.
    of new units to a fleet's medoids; options as :func:`distance_matrix`. Both FRDs must have the same
    grid (rad/s) and channels."""
    if not (isinstance(frd_a, FRD) and isinstance(frd_b, FRD)):
        raise ValidationError("distance needs frdsynth FRDs")
    if frd_a.omega.shape != frd_b.omega.shape or not np.array_equal(frd_a.omega, frd_b.omega):
        raise ValidationError("the two FRDs have different frequency grids")
    if frd_a.channel_names != frd_b.channel_names:
        raise ValidationError(
            f"the two FRDs have different channels: {frd_a.channel_names} and {frd_b.channel_names}")
    return np.sqrt(_squared(_Units(frd_a, band_hz, scale), _Units(frd_b, band_hz, scale), kind))


def describe(kind: str, band_hz, grid_points: int) -> dict:
    """The distance as the fleet's files name it: ``name`` (the kind, e.g. ``"chordal"``), ``title``
    (words for captions), ``band_hz`` and the number of grid points it was taken on."""
    if kind not in KINDS:
        raise ValidationError(f"unknown distance kind {kind!r} ({' or '.join(KINDS)})")
    return {"name": kind, "title": TITLES[kind], "band_hz": [float(b) for b in band_hz],
            "grid_points": int(grid_points)}
