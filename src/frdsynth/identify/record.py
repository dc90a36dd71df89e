"""One identification experiment, validated once (:class:`Record`), and the names of its signals.

The ground floor of :mod:`frdsynth.identify`: the readers (:mod:`.records`, :mod:`.iddata`) build records,
the estimators (:mod:`.estimate`) read them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import ValidationError
from ..io.files import check_sampling_time

__all__ = ["Record", "SignalNames", "signal_vector", "DEFAULT_INPUT", "DEFAULT_OUTPUT", "DEFAULT_REFERENCE",
           "MIN_SAMPLES"]

DEFAULT_INPUT, DEFAULT_OUTPUT, DEFAULT_REFERENCE = "u", "y", "r"
MIN_SAMPLES = 16
MAX_ABS = 1e100  # larger samples would overflow the squares and products of their spectra


@dataclass(frozen=True)
class Record:
    """One experiment: sampled inputs, output and (closed loop) reference on one time base.

    Parameters
    ----------
    source : str
        The file (and experiment) it came from, for messages.
    name : str
        The plant (unit, operating point) it measures.
    Ts : float
        Sampling time in s.
    inputs : (n, m) float
        The candidate input signals (actuator commands), one column each; the experiment excites one.
    input_names : tuple of str
        (m,) their names.
    y : (n,) float
        The output.
    output_name : str
    r : (n,) float, optional
        The reference excitation added in a closed loop (``None``: open loop, or not used).
    reference_name : str, optional
    period : float, optional
        The excitation's period in samples as the file states it (an ``iddata`` ``Period``; ``inf``:
        not periodic); ``None`` when the file does not say.
    unused_reference : str, optional
        The name of a reference signal the file holds that is not used (the loop may have been closed).
    origin : str
        What the record came from, for a name of merged records: the file's stem (the iddata variable's
        name when a file holds several); default ``name``.
    """

    source: str
    name: str
    Ts: float
    inputs: np.ndarray
    input_names: tuple[str, ...]
    y: np.ndarray
    output_name: str = DEFAULT_OUTPUT
    r: np.ndarray | None = field(default=None)
    reference_name: str | None = None
    period: float | None = None
    unused_reference: str | None = None
    origin: str = ""

    def __post_init__(self) -> None:
        src = self.source
        check_sampling_time(self.Ts, src, "the sampling time")
        u = np.asarray(self.inputs, dtype=float)
        u = u[:, None] if u.ndim == 1 else u
        y = np.asarray(self.y, dtype=float)
        if u.ndim != 2 or y.ndim != 1:
            raise ValidationError(f"{src}: inputs must be (n, m) and the output (n,); got {u.shape} and {y.shape}")
        if len(self.input_names) != u.shape[1] or len(set(self.input_names)) != u.shape[1]:
            raise ValidationError(f"{src}: {u.shape[1]} input(s) need as many distinct names (got "
                                  f"{', '.join(self.input_names)})")
        signals = [(n, u[:, j]) for j, n in enumerate(self.input_names)] + [(self.output_name, y)]
        r = None if self.r is None else np.asarray(self.r, dtype=float)
        if r is not None:
            signals.append((self.reference_name or DEFAULT_REFERENCE, r))
        for name, x in signals:
            if x.shape != (y.size,):
                raise ValidationError(f"{src}: signal {name!r} has {x.size} samples, {self.output_name!r} "
                                      f"{y.size}; every signal needs one value per sample")
            bad = ~np.isfinite(x)
            if bad.any():
                raise ValidationError(f"{src}: signal {name!r} contains NaN or inf (sample {int(np.argmax(bad)) + 1})")
            big = np.abs(x) > MAX_ABS
            if big.any():
                k = int(np.argmax(big))
                raise ValidationError(f"{src}: signal {name!r} reaches {x[k]:.3g} (sample {k + 1}); beyond {MAX_ABS:g} "
                                      "its spectra would overflow (a corrupt file?)")
        if y.size < MIN_SAMPLES:
            raise ValidationError(f"{src}: {y.size} samples; an identification needs at least {MIN_SAMPLES}")
        if self.period is not None and not (self.period == math.inf or (self.period >= 2 and self.period % 1 == 0)):
            raise ValidationError(f"{src}: the period must be a whole number of samples >= 2 or Inf "
                                  f"(got {self.period:g})")
        if not self.name:
            raise ValidationError(f"{src}: the plant needs a name")
        for a in (u, y) + (() if r is None else (r,)):
            a.setflags(write=False)
        object.__setattr__(self, "Ts", float(self.Ts))
        object.__setattr__(self, "inputs", u)
        object.__setattr__(self, "y", y)
        object.__setattr__(self, "r", r)
        object.__setattr__(self, "input_names", tuple(self.input_names))
        object.__setattr__(self, "origin", self.origin or self.name)

    @property
    def n_samples(self) -> int:
        return self.y.size

    def input(self, name: str) -> np.ndarray:
        """The input signal ``name``, (n,)."""
        return self.inputs[:, self.input_names.index(name)]


def signal_vector(value, src: str, name: str, what: str = "variable") -> np.ndarray:
    """A file's value as one real, finite, non-empty signal vector (n,): a 1-D array, or a 2-D array
    with one row or one column (as MATLAB holds vectors)."""
    label = f"{what} {name!r}"
    try:
        arr = np.asarray(value)
    except ValueError:  # ragged nested sequences
        raise ValidationError(f"{src}: {label} must be one vector of numbers") from None
    if arr.dtype.kind in "USO":
        got = "text" if arr.dtype.kind in "US" else "a cell or struct"
        raise ValidationError(f"{src}: {label} must be numbers (got {got})")
    if arr.dtype.kind == "c":
        raise ValidationError(f"{src}: {label} is complex; a time-domain signal is real")
    if arr.dtype.kind not in "biuf":
        raise ValidationError(f"{src}: {label} must be numbers (got dtype {arr.dtype})")
    if arr.ndim > 2 or (arr.ndim == 2 and min(arr.shape) > 1):
        shape = " x ".join(str(s) for s in arr.shape)
        raise ValidationError(f"{src}: {label} is a {arr.ndim}-D array ({shape}); give one vector per signal")
    vec = arr.astype(float).reshape(-1)
    if vec.size == 0:
        raise ValidationError(f"{src}: {label} is empty")
    bad = ~np.isfinite(vec)
    if bad.any():
        raise ValidationError(f"{src}: {label} contains NaN or inf (sample {int(np.argmax(bad)) + 1})")
    return vec


@dataclass(frozen=True)
class SignalNames:
    """The signal names asked for: ``inputs`` None for the defaults (``u``; an iddata's every input),
    ``output`` None for ``y`` (an iddata's only output), ``reference`` None for no reference."""

    inputs: tuple[str, ...] | None = None
    output: str | None = None
    reference: str | None = None
