"""From records to an FRD with std: which input each experiment excites, which records form a plant,
periodic or Welch estimation, and one common frequency grid.

- **Channels.** A record's candidate inputs are the ``--input`` names it holds (an iddata's input
  columns); exactly one of them may vary, the excited actuator, whose name is the channel's (renamed by
  ``channels``). The others must be constant (quiet) or not recorded: one experiment per actuator.
- **Plants.** With one channel every record is a plant. With several, the k-th record exciting each
  channel belongs to plant k (each channel needs as many records), named by what their names share
  (``op1_vcm``, ``op1_pzt`` -> ``op1``). ``merge``: all records of a channel are pooled into one plant
  (their periods or segments averaged together).
- **Method.** Periodic when a period is known (``period``, or the record's own, e.g. an iddata
  ``Period``) or found in the excitation (:func:`.periodic.find_period`) and confirmed by its repetition;
  else Welch (:mod:`.welch`); ``periodic=False`` forces Welch. Every record of one FRD is estimated the
  same way on the same period or segment length and sampling time.
- **Closed loop.** A record with a reference r is estimated through r (X = r), never from Y/U.
- **Grid.** The bins excited in every experiment; the others are dropped (and a note says so).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..frd import FRD
from . import periodic as P
from . import welch as W
from .record import Record

__all__ = ["IdentifySettings", "ChannelEstimate", "Identification", "identify"]

_QUIET_RTOL = 1e-9  # an input whose peak-to-peak is below this fraction of its magnitude is constant


@dataclass(frozen=True)
class IdentifySettings:
    """How to estimate (validated at construction).

    Parameters
    ----------
    period : int, optional
        The excitation's period in samples (``--period``); None: the record's own, else found.
    periodic : bool
        False (``--no-period``): Welch, whatever the excitation.
    drop_periods : int
        Whole periods dropped at the start for the transient (default 1).
    segment : int, optional
        Welch segment length in samples; None: :func:`.welch.default_segment` of the shortest record.
    merge : bool
        Pool all records of a channel into one plant.
    inputs : tuple of str, optional
        The order of the channels (the ``--input`` names); None: the order in which records name them.
    channels : tuple of str, optional
        Channel names, one per channel in that order (default: the inputs' names).
    """

    period: int | None = None
    periodic: bool = True
    drop_periods: int = 1
    segment: int | None = None
    merge: bool = False
    inputs: tuple[str, ...] | None = None
    channels: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.period is not None and (int(self.period) != self.period or self.period < 2):
            raise ValidationError(f"--period must be a whole number of samples >= 2 (got {self.period})")
        if self.period is not None and not self.periodic:
            raise ValidationError("--period and --no-period contradict each other: give one")
        if self.drop_periods < 0:
            raise ValidationError(f"--drop-periods must be >= 0 (got {self.drop_periods})")
        if self.segment is not None and self.segment < W.MIN_SEGMENT:
            raise ValidationError(f"--segment must be at least {W.MIN_SEGMENT} samples (got {self.segment})")
        if self.channels is not None and len(set(self.channels)) != len(self.channels):
            raise ValidationError(f"--channel names must differ (got {', '.join(self.channels)})")


@dataclass(frozen=True)
class ChannelEstimate:
    """The estimate of one plant's one channel, with how it was made.

    Parameters
    ----------
    plant, channel : str
    input_name : str
        The excited input's name in the records.
    sources : tuple of str
        The records it rests on.
    method : {"periodic", "welch"}
    closed_loop : bool
        Estimated through the reference r.
    samples : int
        Samples of the records, summed.
    period : int, optional
        Periodic: N samples.
    period_source : {"--period", "the file", "found"}, optional
        Where N comes from: the settings, the records' own (an iddata ``Period``), or detected in the
        excitation and confirmed by its repetition.
    periods, periods_dropped : int, optional
        Periodic: M periods averaged (summed over merged records), and dropped per record.
    segment, segments : int, optional
        Welch: L samples, K segments.
    n_d : float, optional
        Welch: the degrees of freedom of the std.
    freq_hz_all : (K_all,) float
        Every bin's frequency (Hz) of the period or segment.
    power : (K_all,) float
        The excitation's power on every bin (|X|^2 per period or segment).
    excited : (K_all,) bool
    freq_hz, G, std : (M,) float, complex, float
        The estimate on this experiment's excited bins.
    coherence : (M,) float, optional
        Welch: gamma^2.
    """

    plant: str
    channel: str
    input_name: str
    sources: tuple[str, ...]
    method: str
    closed_loop: bool
    samples: int
    freq_hz_all: np.ndarray
    power: np.ndarray
    excited: np.ndarray
    freq_hz: np.ndarray
    G: np.ndarray
    std: np.ndarray
    coherence: np.ndarray | None = None
    period: int | None = None
    period_source: str | None = None
    periods: int | None = None
    periods_dropped: int | None = None
    segment: int | None = None
    segments: int | None = None
    n_d: float | None = None


@dataclass(frozen=True)
class Identification:
    """The identified FRD and how it was made.

    Parameters
    ----------
    frd : FRD
        Plants x channels x frequencies, with ``std``.
    method : {"periodic", "welch"}
    estimates : tuple of ChannelEstimate
        One per plant and channel, in the FRD's order (plant-major).
    coherence : (plants, channels, N) float, optional
        Welch: gamma^2 on the FRD's grid.
    periods : (plants, channels) int, optional
        Periodic: the number of periods each estimate averages.
    settings : IdentifySettings
        The settings it was made with.
    notes : tuple of str
        What a user should know (unused references, dropped bins), one line each.
    """

    frd: FRD
    method: str
    estimates: tuple[ChannelEstimate, ...]
    settings: IdentifySettings
    coherence: np.ndarray | None = None
    periods: np.ndarray | None = None
    notes: tuple[str, ...] = field(default=())

    def extra_arrays(self) -> dict[str, np.ndarray]:
        """The arrays written beside the FRD in its ``.npz``: ``coherence`` or ``periods``."""
        return {"coherence": self.coherence} if self.coherence is not None else {"periods": self.periods}


def _excited_input(rec: Record) -> str:
    """The one input of ``rec`` that varies (the others are quiet)."""
    moving = []
    for j, name in enumerate(rec.input_names):
        x = rec.inputs[:, j]
        if np.ptp(x) > _QUIET_RTOL * np.max(np.abs(x)):
            moving.append(name)
    if not moving:
        which = " and ".join(repr(n) for n in rec.input_names)
        raise ValidationError(f"{rec.source}: input {which} is constant: nothing excites the plant")
    if len(moving) > 1:
        rms = ", ".join(f"{n} {np.std(rec.input(n)):.3g}" for n in moving)
        raise ValidationError(f"{rec.source}: inputs {' and '.join(repr(n) for n in moving)} both vary (RMS {rms}); "
                              "frdsynth identify needs one experiment per actuator, the other inputs constant (or not "
                              "recorded)")
    return moving[0]


def _common_name(records: list[Record]) -> str:
    """What the records' names share at the start (``op1_vcm``, ``op1_pzt`` -> ``op1``), else the file they
    all come from (the experiments of one iddata), else the first name."""
    names = [r.name for r in records]
    prefix = os.path.commonprefix(names).rstrip("_-. ")
    if len(set(names)) == 1 or prefix:
        return names[0] if len(set(names)) == 1 else prefix
    origins = {r.origin for r in records}
    return origins.pop() if len(origins) == 1 else names[0]


def _unique(names: list[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        k, candidate = 2, n
        while candidate in out:
            candidate, k = f"{n}_{k}", k + 1
        out.append(candidate)
    return out


def _groups(records: list[Record], settings: IdentifySettings):
    """(channel order, input -> channel name, plants: [(name, {input: [records]})])."""
    by_input: dict[str, list[Record]] = {}
    for rec in records:
        by_input.setdefault(_excited_input(rec), []).append(rec)
    idle = [n for n in settings.inputs or () if n not in by_input]
    if idle:
        raise ValidationError(f"no record excites the input {idle[0]!r} (each --input is an actuator: give the "
                              "records of its experiments, or leave it out)")
    order = list(settings.inputs) if settings.inputs else list(by_input)
    names = settings.channels or tuple(order)
    if len(names) != len(order):
        raise ValidationError(f"{len(names)} --channel name(s) for {len(order)} excited input(s) "
                              f"({', '.join(order)}); give one per input, in the order of --input")
    channel = dict(zip(order, names))
    if settings.merge:
        plant_name = _common_name(records)
        return order, channel, [(plant_name, {i: by_input[i] for i in order})]
    counts = {i: len(by_input[i]) for i in order}
    if len(set(counts.values())) > 1:
        listing = "; ".join(f"{len(by_input[i])} excite {i} ({', '.join(r.source for r in by_input[i])})"
                            for i in order)
        raise ValidationError(f"the records do not pair up into plants: {listing}; each plant needs one experiment "
                              "per actuator (the k-th of each makes plant k), or --merge")
    plants = [(_common_name([by_input[i][k] for i in order]), {i: [by_input[i][k]] for i in order})
              for k in range(counts[order[0]])]
    return order, channel, [(n, g) for n, (_, g) in zip(_unique([p[0] for p in plants]), plants)]


def _excitation(rec: Record, name: str) -> np.ndarray:
    return rec.r if rec.r is not None else rec.input(name)


def _period_of(rec: Record, name: str, settings: IdentifySettings) -> tuple[int | None, str | None]:
    """(period in samples or None for Welch, where it comes from: see ChannelEstimate.period_source)."""
    if not settings.periodic:
        return None, None
    x = _excitation(rec, name)
    signal = repr(rec.reference_name) if rec.r is not None else repr(name)
    stated = settings.period if settings.period is not None else rec.period
    if stated == math.inf:
        return None, None
    if stated is not None:
        N = int(stated)
        if 2 * N > x.size:
            raise ValidationError(f"{rec.source}: a period of {N} samples does not repeat in {x.size} samples")
        d = P.mismatch(x)[N]
        if d > P.PERIOD_MISMATCH:
            given = "--period" if settings.period is not None else "the file's Period"
            raise ValidationError(f"{rec.source}: {given} is {N} samples, but {signal} does not repeat with it (what "
                                  f"changes from period to period is {100 * d:.1f} % of its power); "
                                  + ("a closed loop? give --reference; " if rec.r is None else "")
                                  + "or --no-period for a non-periodic estimate")
        return N, "--period" if settings.period is not None else "the file"
    found = P.find_period(x)
    return found, None if found is None else "found"


def _estimate_channel(plant: str, channel: str, name: str, recs: list[Record], settings: IdentifySettings,
                      segment: int) -> ChannelEstimate:
    periods = [_period_of(r, name, settings) for r in recs]
    Ns = {p for p, _ in periods}
    if len(Ns) > 1:
        raise ValidationError(f"the records of {plant} ({', '.join(r.source for r in recs)}) have different periods "
                              f"({', '.join('none' if p is None else str(p) for p in Ns)}); merge only like records")
    N = Ns.pop()
    Ts = recs[0].Ts
    common = dict(plant=plant, channel=channel, input_name=name, sources=tuple(r.source for r in recs),
                  closed_loop=recs[0].r is not None, samples=sum(r.n_samples for r in recs))
    if N is not None:
        spectra = [P.period_spectra(r.input(name), r.y, r.r, period=N, drop=settings.drop_periods, src=r.source)
                   for r in recs]
        est = P.periodic_estimate(spectra)
        bins_all = np.arange(1, N // 2 + 1)
        return ChannelEstimate(**common, method="periodic", freq_hz_all=bins_all / (N * Ts), power=est.power,
                               excited=est.excited, freq_hz=est.bins / (N * Ts), G=est.G, std=est.std, period=N,
                               period_source=periods[0][1], periods=est.periods,
                               periods_dropped=settings.drop_periods)
    sums = [W.segment_sums(r.input(name), r.y, _excitation(r, name), segment=segment, src=r.source) for r in recs]
    total = sums[0]
    for s in sums[1:]:
        total = total + s
    est = W.welch_estimate(total)
    bins_all = np.arange(1, segment // 2 + 1)
    return ChannelEstimate(**common, method="welch", freq_hz_all=bins_all / (segment * Ts), power=est.power,
                           excited=est.excited, freq_hz=est.bins / (segment * Ts), G=est.G, std=est.std,
                           coherence=est.coherence, segment=segment, segments=est.count, n_d=est.n_d)


def _checked(e: ChannelEstimate) -> ChannelEstimate:
    if e.freq_hz.size < 2:
        raise ValidationError(f"{'; '.join(e.sources)}: the excitation of {e.input_name!r} excites "
                              f"{e.freq_hz.size} frequency bin(s) (an FRD needs at least 2)")
    return e


def _notes(records: list[Record]) -> list[str]:
    return [f"{r.source} holds a reference {r.unused_reference!r} that is not used: if the loop was closed, the "
            f"estimate from Y/U is biased towards -1/K where fed-back noise is comparable to the excitation (give "
            f"--reference {r.unused_reference})" for r in records if r.unused_reference]


def identify(records: list[Record], settings: IdentifySettings | None = None) -> Identification:
    """Estimate the FRD (with std) of the plants the records measure.

    Parameters
    ----------
    records : list of Record
        The experiments (:func:`.records.read_records`).
    settings : IdentifySettings, optional

    Returns
    -------
    Identification

    Raises
    ------
    ValidationError
        Records that cannot make one FRD (the message names the record and why).
    """
    settings = settings or IdentifySettings()
    if not records:
        raise ValidationError("no records to identify")
    Ts = records[0].Ts
    for r in records[1:]:
        if not math.isclose(r.Ts, Ts, rel_tol=1e-9):
            raise ValidationError(f"{r.source}: Ts = {r.Ts:g} s, but {records[0].source} has {Ts:g} s; one FRD needs "
                                  "one sampling time")
    order, channel, plants = _groups(records, settings)
    segment = settings.segment or W.default_segment(min(r.n_samples for r in records))
    estimates = [_checked(_estimate_channel(name, channel[i], i, group[i], settings, segment))
                 for name, group in plants for i in order]
    methods = {(e.method, e.period) for e in estimates}
    if len(methods) > 1:
        listing = "; ".join(f"{e.plant} {e.channel}: " + (f"period {e.period}" if e.period else "not periodic")
                            for e in estimates)
        raise ValidationError(f"the records are not alike ({listing}); one FRD needs one period (or none) for all: "
                              "--period N, or --no-period")
    common = estimates[0].excited.copy()
    for e in estimates[1:]:
        common &= e.excited
    if common.sum() < 2:
        raise ValidationError(f"the experiments share {int(common.sum())} excited frequency bin(s); an FRD needs at "
                              "least 2")
    notes = _notes(records)
    dropped = int(np.logical_or.reduce([e.excited for e in estimates]).sum() - common.sum())
    if dropped:
        notes.append(f"{dropped} frequency bin(s) excited in some experiments only are left out; the FRD has the "
                     f"{int(common.sum())} excited in all")
    freq_hz = estimates[0].freq_hz_all[common]
    shape = (len(plants), len(order), freq_hz.size)

    def on_grid(values_of) -> np.ndarray:
        out = np.empty(shape, dtype=np.result_type(values_of(estimates[0])))
        for n, e in enumerate(estimates):
            keep = common[e.excited]  # the common bins among this estimate's own
            out[n // len(order), n % len(order)] = values_of(e)[keep]
        return out
    frd = FRD(2 * np.pi * freq_hz, on_grid(lambda e: e.G), Ts, tuple(name for name, _ in plants),
              tuple(channel[i] for i in order), std=on_grid(lambda e: e.std))
    method = estimates[0].method
    coherence = on_grid(lambda e: e.coherence) if method == "welch" else None
    periods = (np.array([e.periods for e in estimates]).reshape(shape[:2]) if method == "periodic" else None)
    return Identification(frd, method, tuple(estimates), settings, coherence, periods, tuple(notes))
