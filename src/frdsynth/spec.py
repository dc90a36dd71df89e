"""Declarative design specifications: H-infinity constraints, the objective (H2 terms and H-infinity
objectives) and H2 constraints.

Closed-loop maps (METHOD section 2), for a plant G = [G_1 .. G_n] and K = X/Y, P = Y + sum_j G_j X_j:

* ``S``  = Y/P            (output disturbance -> error, and -> head position)
* ``T``  = sum_j G_j X_j/P (sensor-side noise, RRO -> position)
* ``U``  = X_j/P          (disturbance -> actuator j input), needs ``channel``
* ``Y``  = G_j X_j/P      (disturbance -> actuator j output, e.g. the PZT stroke), needs ``channel``
* ``L``  = G_j X_j/Y      (the open loop G_j K_j of channel j), needs ``channel``; an H-infinity bound on
  it keeps the loop gain low where the data cannot resolve the plant's phase (``frdsynth.verify.winding``)

``actuators`` selects the channels that act (the others fail: G_j = 0); ``None`` means all.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import ValidationError
from .frd import FRD, Spectrum

MAPS = ("S", "T", "U", "Y", "L")


@dataclass(frozen=True)
class Weight:
    """A frequency-dependent weight |W(omega)| >= 0 for an H-infinity constraint ||W M|| < 1.

    Build it with one of the class methods; :meth:`magnitude` evaluates it on a grid (rad/s).
    """

    kind: str
    data: tuple

    @classmethod
    def constant(cls, value: float) -> "Weight":
        if not np.isfinite(value) or value < 0:
            raise ValidationError(f"weight must be finite and non-negative (got {value!r})")
        return cls("constant", (float(value),))

    @classmethod
    def bound(cls, value: float) -> "Weight":
        """|M| <= value everywhere (W = 1/value)."""
        if not np.isfinite(value) or value <= 0:
            raise ValidationError(f"a bound must be positive (got {value!r})")
        return cls.constant(1.0 / value)

    @classmethod
    def tf(cls, num, den, *, Ts: float | None = None) -> "Weight":
        """A rational weight: continuous ``num(s)/den(s)`` (Ts None) or discrete in z (Ts given);
        coefficients in descending powers."""
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))) or not np.any(den):
            raise ValidationError("weight transfer function coefficients must be finite, den non-zero")
        return cls("tf", (num, den, Ts))

    @classmethod
    def frd(cls, omega, values) -> "Weight":
        """Sampled weight on a grid; it must equal the design grid exactly (no interpolation)."""
        omega = np.asarray(omega, dtype=float)
        values = np.abs(np.asarray(values))
        if omega.shape != values.shape or omega.ndim != 1:
            raise ValidationError("weight FRD: omega and values must be 1-D of equal length")
        if not np.all(np.isfinite(values)):
            raise ValidationError("weight FRD contains NaN or inf")
        return cls("frd", (omega, values))

    @classmethod
    def points(cls, omega, values) -> "Weight":
        """A weight given at some frequencies (rad/s) only, zero (no bound) at every other one: a bound
        that applies at measured points, whatever grid of them is evaluated."""
        omega = np.asarray(omega, dtype=float)
        values = np.abs(np.asarray(values, dtype=float))
        if omega.shape != values.shape or omega.ndim != 1 or np.any(np.diff(omega) <= 0):
            raise ValidationError("point weight: omega (increasing) and values must be 1-D of equal length")
        if not np.all(np.isfinite(values)):
            raise ValidationError("point weight contains NaN or inf")
        return cls("points", (omega, values))

    @classmethod
    def piecewise_db(cls, freq_hz, db, *, inverse: bool = False) -> "Weight":
        """Magnitude in dB, linear in log10(frequency) between the breakpoints, constant outside.

        ``inverse=True`` gives the breakpoints of the bound |M| <= 1/|W| instead (the "inverse weight"
        that Bode plots show dashed).
        """
        f = np.asarray(freq_hz, dtype=float)
        d = np.asarray(db, dtype=float)
        if f.ndim != 1 or f.shape != d.shape or f.size < 1:
            raise ValidationError("piecewise weight: frequencies and dB values must be lists of equal length")
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(d))) or np.any(f <= 0):
            raise ValidationError("piecewise weight: frequencies must be positive and values finite")
        if np.any(np.diff(f) <= 0):
            raise ValidationError("piecewise weight: frequencies must be strictly increasing")
        return cls("pwl_db", (f, -d if inverse else d))

    def magnitude(self, omega: np.ndarray) -> np.ndarray:
        """|W| at ``omega`` (rad/s), shape (N,)."""
        omega = np.asarray(omega, dtype=float)
        if self.kind == "constant":
            return np.full(omega.shape, self.data[0])
        if self.kind == "tf":
            num, den, Ts = self.data
            x = np.exp(1j * omega * Ts) if Ts else 1j * omega
            return np.abs(np.polyval(num, x) / np.polyval(den, x))
        if self.kind == "frd":
            w, v = self.data
            if w.shape != omega.shape or not np.allclose(w, omega, rtol=1e-12, atol=0):
                raise ValidationError("a sampled (FRD) weight must be given on the design grid exactly")
            return v
        if self.kind == "points":
            w, v = self.data
            i = np.clip(np.searchsorted(w, omega), 0, w.size - 1)
            hit = np.abs(w[i] - omega) <= 1e-9 * np.abs(omega)
            return np.where(hit, v[i], 0.0)
        f, d = self.data
        return 10 ** (np.interp(np.log10(omega / (2 * np.pi)), np.log10(f), d) / 20)


@dataclass(frozen=True)
class HinfConstraint:
    """||W M||_inf < 1 for every plant (or the listed ``plants``), with the ``actuators`` acting."""

    map: str
    weight: Weight
    channel: str | None = None
    actuators: tuple[str, ...] | None = None
    plants: tuple[int, ...] | None = None
    name: str = ""

    def __post_init__(self) -> None:
        _check_map(self.map, self.channel)
        if not self.name:
            object.__setattr__(self, "name", f"Hinf {_label(self.map, self.channel, self.actuators)}")


@dataclass(frozen=True)
class HinfObjective:
    """Minimise ``scale`` * ||W M||_inf^2, the largest weighted level over the plants (or the listed
    ``plants``) and frequencies, with the ``actuators`` acting. The square keeps the units of the H2 terms
    (variances) beside which it may stand in the objective (a weighted sum)."""

    map: str
    weight: Weight
    channel: str | None = None
    actuators: tuple[str, ...] | None = None
    plants: tuple[int, ...] | None = None
    scale: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        _check_map(self.map, self.channel)
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValidationError(f"H-infinity objective scale must be positive (got {self.scale!r})")
        if not self.name:
            object.__setattr__(self, "name", f"min Hinf {_label(self.map, self.channel, self.actuators)}")

    @property
    def label(self) -> str:
        return self.name

    def stability_only(self) -> HinfConstraint:
        """This objective's loop as a constraint of zero weight: no bound, only the Re-condition of its
        cones (the stability of its loop), for the problems that leave the objective out (the start)."""
        return HinfConstraint(self.map, Weight.constant(0.0), channel=self.channel, actuators=self.actuators,
                              plants=self.plants, name=f"{self.name}: stability of its loop")


@dataclass(frozen=True)
class H2Term:
    """``scale`` * ||M D||_2^2 averaged over plants; ``spectrum`` names an entry of the spectra dict
    (or is a :class:`Spectrum`) in design units (METHOD section 7).

    ``output`` names one of the data's performance outputs (:attr:`frdsynth.frd.FRD.outputs`): the map is
    then the one to that output, z = d + sum_j G_zj u_j, instead of the measured y the loop feeds back:
    ``S`` (Delta Y + sum_j (G~_j - G~_zj) X_j)/P~, ``T`` and ``Y_j`` with G_zj in the numerator. ``U``
    does not depend on the output and takes none."""

    map: str
    spectrum: str | Spectrum
    channel: str | None = None
    actuators: tuple[str, ...] | None = None
    scale: float = 1.0
    output: str | None = None

    def __post_init__(self) -> None:
        _check_map(self.map, self.channel)
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValidationError(f"H2 term scale must be positive (got {self.scale!r})")
        if self.output is not None and self.map not in ("S", "T", "Y"):
            raise ValidationError(f"map {self.map!r} does not depend on the output; it takes no output")

    @property
    def label(self) -> str:
        sp = self.spectrum if isinstance(self.spectrum, str) else self.spectrum.name
        at = f"@{self.output}" if self.output else ""
        return f"{_label(self.map, self.channel, self.actuators)}{at}·{sp}"


@dataclass(frozen=True)
class H2Constraint:
    """sum of ``terms`` <= ``bound`` (a variance in design units, e.g. nm^2), averaged over the plants
    (``mode="average"``) or for each plant (``mode="each"``)."""

    terms: tuple[H2Term, ...]
    bound: float
    mode: str = "average"
    name: str = ""

    def __post_init__(self) -> None:
        if not self.terms:
            raise ValidationError("an H2 constraint needs at least one term")
        if not (np.isfinite(self.bound) and self.bound > 0):
            raise ValidationError(f"H2 bound must be a positive variance (got {self.bound!r})")
        if self.mode not in ("average", "each"):
            raise ValidationError(f"H2 constraint mode must be 'average' or 'each' (got {self.mode!r})")
        object.__setattr__(self, "terms", tuple(self.terms))
        if not self.name:
            object.__setattr__(self, "name", "H2 " + " + ".join(t.label for t in self.terms))


@dataclass(frozen=True)
class Spec:
    """A complete design specification.

    Parameters
    ----------
    hinf : H-infinity constraints.
    objective : H2 terms whose plant-averaged sum is minimised.
    h2 : H2 constraints.
    hinf_objective : H-infinity objectives: their scaled squared peaks are added to the objective (a
        weighted sum with the H2 terms; with no constraint, their loops alone are kept stable).
    h2_plants : the plants (indices) the H2 terms (objective and constraints) average over; None: all. The
        others then enter the H-infinity constraints only (e.g. plants added for robustness).
    poles_at_one : number r of known plant poles at z = 1 (the VCM's rigid body: 2); every numerator and
        P are multiplied by (1 - z^-1)^r (METHOD section 3).
    margin : relative strictness margin eps: |W N| <= (1 - eps) Re(P conj(Pc))/|Pc|.
    uncertainty_sigma : k of the disks of uncertainty: with data that carry a ``std``, every H-infinity
        constraint and the stability condition hold for every response within k std of the measurement
        (:mod:`frdsynth.problem.assemble`). None: 2 when the data carry a std; 0 ignores the std.
    dc_floor : lower bound on P~ at z = 1 (Delta G(1) X(1) with poles at one), which fixes the sign
        of the loop's DC gain below the grid's first frequency (METHOD section 3).
    """

    hinf: tuple[HinfConstraint, ...] = ()
    objective: tuple[H2Term, ...] = ()
    h2: tuple[H2Constraint, ...] = ()
    poles_at_one: int = 0
    margin: float = 1e-3
    dc_floor: float = 1e-3
    name: str = "custom"
    hinf_objective: tuple[HinfObjective, ...] = ()
    uncertainty_sigma: float | None = None
    h2_plants: tuple[int, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "hinf", tuple(self.hinf))
        object.__setattr__(self, "objective", tuple(self.objective))
        object.__setattr__(self, "h2", tuple(self.h2))
        object.__setattr__(self, "hinf_objective", tuple(self.hinf_objective))
        if self.uncertainty_sigma is not None and not (np.isfinite(self.uncertainty_sigma)
                                                       and self.uncertainty_sigma >= 0):
            raise ValidationError("uncertainty_sigma must be a non-negative number (0 ignores the data's std)")
        if not isinstance(self.poles_at_one, (int, np.integer)) or self.poles_at_one < 0:
            raise ValidationError("poles_at_one must be a non-negative integer")
        if not (np.isfinite(self.dc_floor) and self.dc_floor > 0):
            raise ValidationError("dc_floor must be positive")
        if not (0 <= self.margin < 1):
            raise ValidationError("margin must lie in [0, 1)")
        if self.h2_plants is not None:
            pl = tuple(int(i) for i in self.h2_plants)
            if not pl or len(set(pl)) != len(pl) or min(pl) < 0:
                raise ValidationError("h2_plants must be distinct non-negative plant indices")
            object.__setattr__(self, "h2_plants", pl)
        if not any(c.map != "L" for c in self.hinf + self.hinf_objective):
            raise ValidationError(
                "the specification needs at least one H-infinity constraint or objective on S, T, U or Y (they "
                "guarantee stability; a loop-gain bound L keeps no loop stable)"
            )

    @property
    def objective_loops(self) -> tuple[HinfConstraint, ...]:
        """The loops of the H-infinity objectives as stability-only constraints
        (:meth:`HinfObjective.stability_only`); a loop-gain objective (map L) names no loop."""
        return tuple(c.stability_only() for c in self.hinf_objective if c.map != "L")

    def k_sigma(self, frd: FRD) -> float:
        """The k of the disks of uncertainty on ``frd``: ``uncertainty_sigma``, by default 2 when the data
        carry a std, else 0."""
        if not frd.has_std:
            return 0.0
        return 2.0 if self.uncertainty_sigma is None else float(self.uncertainty_sigma)

    def check_against(self, frd: FRD, spectra: dict[str, Spectrum]) -> None:
        """Raise ``ValidationError`` naming the first channel, spectrum or plant the data lacks."""
        names = set(frd.channel_names)

        def chk_channels(what: str, channel, actuators):
            for c in ([channel] if channel else []) + list(actuators or ()):
                if c not in names:
                    raise ValidationError(
                        f"{what}: unknown channel {c!r}; the data has {', '.join(frd.channel_names)}"
                    )

        if self.h2_plants is not None and max(self.h2_plants) >= frd.n_plants:
            raise ValidationError(f"h2_plants: plant index out of range (the data has {frd.n_plants} plants)")
        for c in self.hinf + self.hinf_objective:
            chk_channels(c.name, c.channel, c.actuators)
            if c.plants is not None and any(not 0 <= i < frd.n_plants for i in c.plants):
                raise ValidationError(f"{c.name}: plant index out of range (the data has {frd.n_plants} plants)")
        for t in self.objective + tuple(t for h in self.h2 for t in h.terms):
            chk_channels(t.label, t.channel, t.actuators)
            if t.output is not None and t.output not in (frd.outputs or {}):
                known = ", ".join(sorted(frd.outputs or {})) or "none"
                raise ValidationError(f"{t.label}: the data has no output {t.output!r} (outputs: {known})")
            if isinstance(t.spectrum, str):
                if t.spectrum not in spectra:
                    known = ", ".join(sorted(spectra)) or "none"
                    raise ValidationError(f"{t.label}: unknown disturbance spectrum {t.spectrum!r} (known: {known})")
                sp = spectra[t.spectrum]
            else:
                sp = t.spectrum
            if sp.omega.shape != frd.omega.shape or not np.allclose(sp.omega, frd.omega, rtol=1e-12, atol=0):
                raise ValidationError(f"{t.label}: spectrum is not on the design grid")
            sp.for_plants(frd.n_plants)


def _check_map(m: str, channel) -> None:
    if m not in MAPS:
        raise ValidationError(f"unknown closed-loop map {m!r}; choose one of {', '.join(MAPS)}")
    if m in ("U", "Y", "L") and not channel:
        raise ValidationError(f"map {m!r} needs a channel")
    if m in ("S", "T") and channel:
        raise ValidationError(f"map {m!r} takes no channel")


def _label(m: str, channel, actuators) -> str:
    base = f"{m}_{channel}" if channel else m
    return base + (f" [{'+'.join(actuators)} only]" if actuators else "")
