"""Measured frequency response data from files: CSV, NumPy ``.npz``, MATLAB ``.mat`` (v5 and v7.3).

Every reader returns an :class:`~frdsynth.frd.FRD`; every malformation is a one-line
:class:`~frdsynth.errors.ValidationError` naming the file and the line, column or field.

File conventions
----------------
CSV (one file per plant)
    ``#`` starts a comment line; blank lines are skipped. The first other line is the header; fields are
    separated by commas (or by tabs when the header has no comma; a header separated by semicolons, as
    European-locale spreadsheets export, is refused with a message saying so). The first column is ``freq_hz``
    (frequency in Hz, strictly increasing, positive, at most the Nyquist frequency ``1/(2 Ts)``). Every
    further column is ``<channel>_<unit>``, and each channel has exactly one pair of columns:

    ========================================  =============================================
    columns                                   response
    ========================================  =============================================
    ``<ch>_re``, ``<ch>_im``                  ``re + 1j*im``
    ``<ch>_mag_db``, ``<ch>_phase_deg``       ``10**(mag_db/20) * exp(1j*deg2rad(phase))``
    ``<ch>_mag_db``, ``<ch>_phase_rad``       ``10**(mag_db/20) * exp(1j*phase)``
    ``<ch>_mag``, ``<ch>_phase_deg|rad``      linear magnitude (non-negative)
    ========================================  =============================================

    A channel may add a ``<ch>_std`` column: the standard deviation of the complex response at each
    frequency (same units as the response's magnitude; e.g. from ``frdsynth identify``); then every
    channel needs one. Example: ``freq_hz,vcm_re,vcm_im,pzt_mag_db,pzt_phase_deg``. Unit suffixes are matched without regard
    to case; channel names keep their case and are ordered by first appearance. The plant is named after
    the file's stem. CSV carries no sampling time: ``Ts`` must be given.
``.npz``
    ``freq_hz`` (N,) in Hz *or* ``omega`` (N,) in rad/s; ``response`` (plants, channels, N) complex (or
    (N,) for one plant and one channel); optional ``Ts`` (scalar, s), ``channel_names``, ``plant_names``
    (string arrays), ``std`` (the shape of ``response``, real, non-negative: the standard deviation of
    each value).
MATLAB ``.mat``, v5 (``save -v7``) or v7.3 (``save -v7.3``, HDF5)
    ``freq_hz`` or ``omega`` (vector); ``response`` either ``plants x channels x N`` or, for one plant,
    ``N x channels`` (a vector: one plant, one channel); optional ``Ts`` (scalar, s), ``channel_names``,
    ``plant_names`` (cell arrays of char or char rows), ``std`` (the shape of ``response``). Complex v7.3 data is the HDF5 compound
    ``{real, imag}`` MATLAB writes; v7.3 arrays are stored transposed and read back in MATLAB's order.
    The file is read by :func:`frdsynth.io.matlab.load_mat`, which checks a v5 file's structure before scipy
    reads it (a corrupt file is an error, never a crash).
Pickle (``.pkl``, ``.pickle``)
    A python-control ``FrequencyResponseData`` or a list of them (one per plant, one output each).
    Channels are named by the systems' ``input_labels`` (the same for every system), plants by their
    ``name``; python-control's default labels and names (``u[0]``, ``sys[3]``) are replaced by ours
    (``u1``, ``plant1``). Loading a pickle runs code from the file: it is read only when asked for
    (``allow_pickle=True``, ``--allow-pickle``), as NumPy's ``np.load`` reads object arrays.

Several files are stacked as plants; they must have the same frequency grid (to 1e-9 relative) and
the same channel set (reordered to the first file's order). They are never interpolated. A file given
twice is refused (it would count one unit as two plants). A file that is not of the format its suffix
names (a text file called ``.mat``, a binary file called ``.csv``, a directory) is a one-line error too.
"""

from __future__ import annotations

import math
import os
import pickle
import re
from pathlib import Path
from typing import Callable, Iterable, Sequence

import numpy as np

from ..errors import ValidationError
from ..formatting import hz
from ..frd import FRD
from .csv_table import read_csv_table
from .files import (check_input_file, check_sampling_time, first_line, given_sampling_time, load_npz,
                    refuse_repeated_files)
from .matlab import load_mat

__all__ = ["read_frd", "read_csv", "read_npz", "read_mat", "read_pickle", "write_csv", "write_npz"]

FORMATS = ("csv", "npz", "mat", "pickle")
_SUFFIX_FORMAT = {".csv": "csv", ".txt": "csv", ".npz": "npz", ".mat": "mat", ".pkl": "pickle", ".pickle": "pickle"}
# longest first, so that "_mag_db" wins over "_db"-less "_mag"
_UNITS = ("mag_db", "phase_deg", "phase_rad", "mag", "std", "re", "im")
_PAIRS = {
    frozenset({"re", "im"}),
    frozenset({"mag_db", "phase_deg"}),
    frozenset({"mag_db", "phase_rad"}),
    frozenset({"mag", "phase_deg"}),
    frozenset({"mag", "phase_rad"}),
}
_PARTNER = {"re": "im", "im": "re", "mag_db": "phase_deg", "mag": "phase_deg", "phase_deg": "mag_db", "phase_rad": "mag_db"}
_GRID_RTOL = 1e-9
# the most an .npz archive may unpack to: a million points of 60 plant-channel pairs, with room to spare
NPZ_MAX_BYTES = 2**30
# the refusal of a pickle that was not allowed (``allow_pickle=False``, the default)
PICKLE_REFUSED = "reading a pickle runs code from the file: pass --allow-pickle if you trust it"
# where the sampling time comes from when a file holds none (CSV never does)
_TS_FROM = "give it with --ts SECONDS (Ts= in Python)"


# ---------------------------------------------------------------------------------------------- checks
def _check_freq_hz(freq_hz: np.ndarray, Ts: float, src: str, where: Callable[[int], str]) -> None:
    """Positive, finite, strictly increasing, at most Nyquist; ``where(k)`` names sample k in messages."""
    if freq_hz.size < 2:
        raise ValidationError(f"{src}: needs at least 2 frequencies (got {freq_hz.size})")
    bad = ~np.isfinite(freq_hz)
    if bad.any():
        raise ValidationError(f"{src}, {where(int(np.argmax(bad)))}: frequency is NaN or inf")
    if freq_hz[0] <= 0:
        raise ValidationError(f"{src}, {where(0)}: frequency must be positive (got {hz(freq_hz[0], 6)} Hz)")
    step = np.diff(freq_hz) <= 0
    if step.any():
        k = int(np.argmax(step)) + 1
        raise ValidationError(
            f"{src}, {where(k)}: frequencies not strictly increasing "
            f"({hz(freq_hz[k], 10)} Hz after {hz(freq_hz[k - 1], 10)} Hz)"
        )
    nyq_hz = 0.5 / Ts
    above = freq_hz > nyq_hz * (1 + 1e-12)
    if above.any():
        k = int(np.argmax(above))
        raise ValidationError(
            f"{src}, {where(k)}: frequency {hz(freq_hz[k], 10)} Hz is above the Nyquist frequency "
            f"{hz(nyq_hz, 10)} Hz (Ts = {Ts:g} s)"
        )


def _resolve_Ts(file_Ts: float | None, Ts: float | None, src: str) -> float:
    if Ts is not None:
        Ts = given_sampling_time(Ts)
    if file_Ts is None:
        if Ts is None:
            raise ValidationError(f"{src}: the file holds no sampling time (field 'Ts'): {_TS_FROM}")
        return Ts
    if Ts is not None and not math.isclose(file_Ts, Ts, rel_tol=1e-12):
        raise ValidationError(f"{src}: field 'Ts' is {file_Ts:g} s but Ts = {Ts:g} s was given")
    return file_Ts


def _names(value, count: int, src: str, field: str) -> tuple[str, ...]:
    """Strings from a NumPy string array, a MATLAB cell array of char, or a char matrix."""
    arr = np.asarray(value)
    if arr.dtype.kind in "US":
        out = [str(v).strip() for v in arr.reshape(-1)]
    elif arr.dtype == object:
        out = []
        for item in arr.reshape(-1):
            item = np.asarray(item)
            if item.dtype.kind not in "US":
                raise ValidationError(f"{src}: field {field!r} must hold strings")
            out.append("".join(str(v) for v in item.reshape(-1)).strip())
    else:
        raise ValidationError(f"{src}: field {field!r} must hold strings")
    if len(out) != count:
        raise ValidationError(f"{src}: field {field!r} has {len(out)} names for {count} entries")
    return tuple(out)


def _response_check(resp: np.ndarray, src: str, field: str = "response") -> np.ndarray:
    if resp.dtype.kind not in "biufc":
        raise ValidationError(f"{src}: field {field!r} must be numeric (got dtype {resp.dtype})")
    resp = resp.astype(complex)
    bad = ~np.isfinite(resp)
    if bad.any():
        i, j, k = np.argwhere(bad)[0]
        raise ValidationError(
            f"{src}: field {field!r} contains NaN or inf (plant {i + 1}, channel {j + 1}, frequency index {k + 1})"
        )
    return resp


def _freq_from_arrays(arrays: dict, src: str) -> tuple[np.ndarray, str]:
    """``freq_hz`` (Hz) from the fields ``freq_hz`` or ``omega`` (rad/s); returns it and the field's name."""
    have = [k for k in ("freq_hz", "omega") if k in arrays]
    if not have:
        raise ValidationError(f"{src}: missing field 'freq_hz' (Hz) or 'omega' (rad/s)")
    if len(have) == 2:
        raise ValidationError(f"{src}: give either field 'freq_hz' or field 'omega', not both")
    field = have[0]
    raw = np.asarray(arrays[field])
    if raw.dtype.kind not in "biuf" or raw.ndim > 2 or (raw.ndim == 2 and min(raw.shape) != 1):
        raise ValidationError(f"{src}: field {field!r} must be a real vector (got shape {raw.shape})")
    vec = raw.astype(float).reshape(-1)
    return (vec if field == "freq_hz" else vec / (2 * np.pi)), field


def _build(freq_hz, resp, Ts, src, freq_field, plant_names, channel_names, stem, std=None) -> FRD:
    _check_freq_hz(freq_hz, Ts, src, lambda k: f"field {freq_field!r} index {k + 1}")
    n_p, n_c, _ = resp.shape
    if plant_names is None:
        plant_names = (stem,) if n_p == 1 else tuple(f"{stem}_{i + 1}" for i in range(n_p))
    if channel_names is None:
        channel_names = tuple(f"u{j + 1}" for j in range(n_c))
    if len(set(channel_names)) != len(channel_names):
        raise ValidationError(f"{src}: field 'channel_names' has duplicates: {', '.join(channel_names)}")
    return FRD(2 * np.pi * freq_hz, resp, Ts, tuple(plant_names), tuple(channel_names), std=std)


# ---------------------------------------------------------------------------------------------- CSV
def _csv_header(names: list[str], src: str) -> list[tuple[str, tuple[int, str], tuple[int, str], int | None]]:
    """Channels of a header: (name, (column, unit), (column, unit), std column or None) in order of first
    appearance."""
    if names[0].lower() != "freq_hz":
        raise ValidationError(f"{src}: column 1 must be 'freq_hz' (frequency in Hz), got {names[0]!r}")
    units: dict[str, dict[str, int]] = {}
    for col, name in enumerate(names[1:], start=1):
        low = name.lower()
        unit = next((u for u in _UNITS if low.endswith("_" + u) and len(low) > len(u) + 1), None)
        if unit is None:
            raise ValidationError(
                f"{src}: column {col + 1} {name!r} has no known unit suffix "
                f"(expected <channel>_re/_im, _mag_db/_mag with _phase_deg/_phase_rad)"
            )
        channel = name[: -len(unit) - 1]
        if unit == "std":
            stds = units.setdefault(channel, {})
            if "std" in stds:
                raise ValidationError(f"{src}: column {col + 1} {name!r} repeats column {stds['std'] + 1}")
            stds["std"] = col
            continue
        got = units.setdefault(channel, {})
        if unit in got:
            raise ValidationError(f"{src}: column {col + 1} {name!r} repeats column {got[unit] + 1}")
        got[unit] = col
    channels = []
    for channel, got in units.items():
        got = {u: c for u, c in got.items() if u != "std"}
        if not got:
            col = units[channel]["std"]
            raise ValidationError(f"{src}: column {col + 1} {names[col]!r} is a std without the channel's response "
                                  f"columns")
        if frozenset(got) not in _PAIRS:
            col, unit = min((c, u) for u, c in got.items())
            if len(got) == 1:
                raise ValidationError(
                    f"{src}: column {col + 1} {names[col]!r} has no matching column "
                    f"'{channel}_{_PARTNER[unit]}'"
                )
            listed = ", ".join(repr(names[c]) for c in sorted(got.values()))
            raise ValidationError(
                f"{src}: columns {listed} of channel {channel!r} are not one pair "
                f"(re/im or mag_db|mag with phase_deg|phase_rad)"
            )
        (c1, u1), (c2, u2) = sorted((c, u) for u, c in got.items())
        channels.append((channel, (c1, u1), (c2, u2), units[channel].get("std")))
    if not channels:
        raise ValidationError(f"{src}: the header names no channel columns after 'freq_hz'")
    with_std = [ch[0] for ch in channels if ch[3] is not None]
    if with_std and len(with_std) != len(channels):
        missing = next(ch[0] for ch in channels if ch[3] is None)
        raise ValidationError(f"{src}: channel {with_std[0]!r} has a '_std' column but {missing!r} has none; "
                              "give a std for every channel or for none")
    return channels


def _to_complex(values: dict[str, np.ndarray], where: Callable[[int], str]) -> np.ndarray:
    """The complex response from one channel's column pair; ``where(k)`` names row k in messages."""
    if "re" in values:
        return values["re"] + 1j * values["im"]
    if "mag_db" in values:
        with np.errstate(over="ignore"):  # an overflow is refused below, with its line
            mag = 10.0 ** (values["mag_db"] / 20.0)
        big = ~np.isfinite(mag)
        if big.any():
            k = int(np.argmax(big))
            raise ValidationError(f"{where(k)}: {values['mag_db'][k]:g} dB is beyond any floating-point number")
    else:
        mag = values["mag"]
        neg = mag < 0
        if neg.any():
            k = int(np.argmax(neg))
            raise ValidationError(f"{where(k)}: linear magnitude must be non-negative (got {mag[k]:g})")
    phase = np.deg2rad(values["phase_deg"]) if "phase_deg" in values else values["phase_rad"]
    return mag * np.exp(1j * phase)


def read_csv(path, *, Ts: float) -> FRD:
    """One plant's frequency response from a CSV file (conventions in the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        The file; the plant is named after its stem.
    Ts : float
        Sampling time in s, required: CSV holds none. Frequencies must not exceed ``1/(2 Ts)`` Hz.

    Returns
    -------
    FRD
        One plant, the file's channels, ``omega = 2 pi freq_hz`` in rad/s.
    """
    src = str(path)
    if Ts is None:
        raise ValidationError(f"{src}: a CSV file holds no sampling time: {_TS_FROM}")
    Ts = given_sampling_time(Ts)
    table = read_csv_table(path, example="freq_hz,vcm_re,vcm_im")
    header, lines = list(table.header), table.lines
    channels = _csv_header(header, src)
    data = table.values()
    _check_freq_hz(data[:, 0], Ts, src, lambda k: f"line {lines[k]}")
    resp = np.empty((1, len(channels), len(lines)), dtype=complex)
    std = np.empty((1, len(channels), len(lines))) if channels[0][3] is not None else None
    for j, (_, (c1, u1), (c2, u2), cs) in enumerate(channels):
        mag_col = c1 if u1.startswith("mag") else c2
        resp[0, j] = _to_complex(
            {u1: data[:, c1], u2: data[:, c2]},
            lambda k: f"{src}, line {lines[k]}, column {mag_col + 1} {header[mag_col]!r}",
        )
        if std is not None:
            neg = data[:, cs] < 0
            if neg.any():
                k = int(np.argmax(neg))
                raise ValidationError(f"{src}, line {lines[k]}, column {cs + 1} {header[cs]!r}: a standard deviation "
                                      f"must be non-negative (got {data[k, cs]:g})")
            std[0, j] = data[:, cs]
    return FRD(2 * np.pi * data[:, 0], resp, Ts, (Path(path).stem,), tuple(ch[0] for ch in channels), std=std)


def write_csv(frd: FRD, directory, *, form: str = "re_im") -> list[Path]:
    """Write one CSV file per plant, ``<directory>/<plant name>.csv``, atomically.

    Parameters
    ----------
    frd : FRD
    directory : str or os.PathLike
    form : {"re_im", "mag_db"}
        Column pairs ``<ch>_re,<ch>_im`` or ``<ch>_mag_db,<ch>_phase_deg`` (and ``<ch>_std`` when the data
        carry a std). Values are written with 17 significant digits (``re_im`` round-trips exactly).

    Returns
    -------
    list of pathlib.Path
        The files written, in plant order.
    """
    from .files import atomic_write_text

    if form not in ("re_im", "mag_db"):
        raise ValidationError(f"form must be 're_im' or 'mag_db' (got {form!r})")
    suffixes = ("re", "im") if form == "re_im" else ("mag_db", "phase_deg")
    if frd.has_std:
        suffixes += ("std",)
    header = ",".join(["freq_hz"] + [f"{c}_{s}" for c in frd.channel_names for s in suffixes])
    out = []
    for i, plant in enumerate(frd.plant_names):
        resp = frd.response[i]
        cols = []
        for j in range(frd.n_channels):
            if form == "re_im":
                cols += [resp[j].real, resp[j].imag]
            else:
                cols += [20 * np.log10(np.abs(resp[j])), np.rad2deg(np.angle(resp[j]))]
            if frd.has_std:
                cols.append(frd.std[i, j])
        table = np.column_stack([frd.freq_hz] + cols)
        body = "\n".join(",".join(repr(float(v)) for v in row) for row in table)
        path = Path(directory) / f"{plant}.csv"
        atomic_write_text(path, f"# Ts = {frd.Ts!r} s\n{header}\n{body}\n")
        out.append(path)
    return out


# ---------------------------------------------------------------------------------------------- npz
def read_npz(path, *, Ts: float | None = None) -> FRD:
    """Frequency responses of one or more plants from a NumPy ``.npz`` archive.

    Parameters
    ----------
    path : str or os.PathLike
        Arrays ``freq_hz`` (N,) Hz or ``omega`` (N,) rad/s, ``response`` (plants, channels, N) complex,
        optional ``Ts`` (s), ``channel_names``, ``plant_names``.
    Ts : float, optional
        Sampling time in s; required when the file has none, checked against the file's otherwise.
    """
    src = str(path)
    arrays = load_npz(path, objects="store names as string arrays", max_bytes=NPZ_MAX_BYTES, what="an FRD file")
    freq_hz, freq_field = _freq_from_arrays(arrays, src)
    if "response" not in arrays:
        raise ValidationError(f"{src}: missing field 'response' (plants, channels, N) complex")
    resp = np.asarray(arrays["response"])
    if resp.ndim == 1:
        resp = resp[None, None, :]
    if resp.ndim != 3 or resp.shape[2] != freq_hz.size:
        raise ValidationError(
            f"{src}: field 'response' must have shape (plants, channels, {freq_hz.size}); got {resp.shape}"
        )
    resp = _response_check(resp, src)
    std = _std_field(arrays, resp, src, reshape=lambda a: a[None, None, :] if a.ndim == 1 else a)
    return _from_arrays(arrays, freq_hz, freq_field, resp, Ts, path, std)


def _std_field(arrays, resp: np.ndarray, src: str, reshape=None) -> np.ndarray | None:
    """The optional ``std`` field: real, finite, non-negative, the shape of ``response``."""
    if "std" not in arrays:
        return None
    raw = np.asarray(arrays["std"])
    if reshape is not None:
        raw = reshape(raw)
    if raw.dtype.kind not in "biuf":
        raise ValidationError(f"{src}: field 'std' must be real numbers (got dtype {raw.dtype})")
    if raw.shape != resp.shape:
        raise ValidationError(f"{src}: field 'std' has shape {raw.shape}; it must have the shape of 'response' "
                              f"{resp.shape}")
    std = raw.astype(float)
    if not np.all(np.isfinite(std)) or np.any(std < 0):
        raise ValidationError(f"{src}: field 'std' must be finite and non-negative")
    return std


def _from_arrays(arrays, freq_hz, freq_field, resp, Ts, path, std=None) -> FRD:
    src = str(path)
    file_Ts = check_sampling_time(arrays["Ts"], src) if "Ts" in arrays else None
    Ts = _resolve_Ts(file_Ts, Ts, src)
    plants = _names(arrays["plant_names"], resp.shape[0], src, "plant_names") if "plant_names" in arrays else None
    channels = (
        _names(arrays["channel_names"], resp.shape[1], src, "channel_names") if "channel_names" in arrays else None
    )
    return _build(freq_hz, resp, Ts, src, freq_field, plants, channels, Path(path).stem, std)


def write_npz(frd: FRD, path, *, extra: dict | None = None) -> None:
    """Write ``frd`` as an ``.npz`` archive (``freq_hz``, ``response``, ``Ts``, names, ``std`` when the data
    carry one, and any ``extra`` arrays, e.g. an identification's ``coherence``), atomically."""
    import io

    from .files import atomic_write_bytes

    buf = io.BytesIO()
    arrays = dict(freq_hz=frd.freq_hz, response=frd.response, Ts=np.float64(frd.Ts),
                  channel_names=np.array(frd.channel_names), plant_names=np.array(frd.plant_names))
    if frd.has_std:
        arrays["std"] = frd.std
    arrays.update(extra or {})
    np.savez(buf, **arrays)
    atomic_write_bytes(path, buf.getvalue())


# ---------------------------------------------------------------------------------------------- MATLAB
def _mat_response(raw: np.ndarray, n: int, src: str) -> np.ndarray:
    """MATLAB ``plants x channels x N`` or ``N x channels`` (or a vector) as (plants, channels, N)."""
    if raw.ndim == 3 and raw.shape[2] == n:
        return raw
    if raw.ndim == 2 and 1 in raw.shape and raw.size == n:
        return raw.reshape(1, 1, n)
    if raw.ndim == 2 and raw.shape[0] == n:
        return raw.T[None, :, :]
    shape = "x".join(str(s) for s in raw.shape)
    raise ValidationError(
        f"{src}: field 'response' is {shape}; expected plants x channels x {n} or {n} x channels"
    )


def read_mat(path, *, Ts: float | None = None) -> FRD:
    """Frequency responses from a MATLAB MAT-file, v5 (scipy) or v7.3 (HDF5, via h5py).

    Parameters
    ----------
    path : str or os.PathLike
        Variables ``freq_hz`` (Hz) or ``omega`` (rad/s); ``response`` ``plants x channels x N`` or
        ``N x channels`` for one plant; optional ``Ts`` (s), ``channel_names``, ``plant_names``.
    Ts : float, optional
        Sampling time in s; required when the file has none, checked against the file's otherwise.
    """
    mat = load_mat(path)
    src, arrays = mat.source, mat.variables
    for name in ("freq_hz", "omega", "response", "std", "Ts", "channel_names", "plant_names"):
        if name in mat.unreadable:
            raise ValidationError(f"{src}: variable {name!r} is {mat.unreadable[name]}, which frdsynth does not read")
    freq_hz, freq_field = _freq_from_arrays(arrays, src)
    if "response" not in arrays:
        raise ValidationError(f"{src}: missing variable 'response' (plants x channels x N)")
    resp = _response_check(_mat_response(np.asarray(arrays["response"]), freq_hz.size, src), src)
    std = _std_field(arrays, resp, src, reshape=lambda a: _mat_response(a, freq_hz.size, src))
    return _from_arrays(arrays, freq_hz, freq_field, resp, Ts, path, std)


# ---------------------------------------------------------------------------------------------- pickle
def read_pickle(path, *, Ts: float | None = None, allow_pickle: bool = False) -> FRD:
    """python-control ``FrequencyResponseData`` (one, or a list: one per plant) from a pickle.

    Parameters
    ----------
    path : str or os.PathLike
    Ts : float, optional
        Sampling time in s; required when the systems carry none, checked against theirs otherwise.
    allow_pickle : bool
        Unpickling runs code from the file, so it is refused (a one-line ``ValidationError``) unless this
        is True: pass it for files you trust only (NumPy's ``allow_pickle`` rule).
    """
    src = str(path)
    check_input_file(path, "pickle")
    if not allow_pickle:
        raise ValidationError(f"{src}: {PICKLE_REFUSED}")
    try:
        with open(path, "rb") as fh:
            obj = pickle.load(fh)
    except Exception as exc:  # noqa: BLE001 - unpickling runs the file's code, which may raise anything
        raise ValidationError(f"{src}: not a readable pickle ({type(exc).__name__}: {first_line(exc)})") from None
    return _from_objects(obj, Ts, src)


def _from_objects(obj, Ts, src: str) -> FRD:
    if isinstance(obj, FRD):
        if Ts is not None and not math.isclose(obj.Ts, given_sampling_time(Ts), rel_tol=1e-12):
            raise ValidationError(f"{src}: Ts is {obj.Ts:g} s but Ts = {Ts:g} s was given")
        return obj
    systems = list(obj) if isinstance(obj, (list, tuple)) else [obj]
    if not systems:
        raise ValidationError(f"{src}: an empty list, no python-control FrequencyResponseData")
    for n, s in enumerate(systems):
        if not (hasattr(s, "omega") and hasattr(s, "frdata")):
            raise ValidationError(
                f"{src}: item {n + 1} is a {type(s).__name__}, not a python-control FrequencyResponseData"
            )
    labels = _channel_labels(systems[0])
    for n, s in enumerate(systems[1:], start=2):
        other = _channel_labels(s)
        if other != labels:
            raise ValidationError(
                f"{src}: item {n}'s input labels ({', '.join(other)}) differ from item 1's ({', '.join(labels)})"
            )
    try:
        return FRD.from_control(systems, Ts=Ts, channel_names=labels, plant_names=_plant_labels(systems))
    except ValidationError as exc:
        raise ValidationError(f"{src}: {exc}") from None
    except (TypeError, ValueError, AttributeError) as exc:  # objects that only look like python-control's
        raise ValidationError(f"{src}: not python-control FrequencyResponseData ({first_line(exc)})") from None


def _channel_labels(system) -> tuple[str, ...]:
    """The channel names of a python-control system: its ``input_labels``, with python-control's
    default labels ``u[0]``, ``u[1]``, ... (names nobody gave) replaced by our defaults ``u1``, ``u2``."""
    labels = [str(v) for v in getattr(system, "input_labels", ())]
    return tuple(f"u{j + 1}" if re.fullmatch(r"u\[\d+\]", v) else v for j, v in enumerate(labels))


def _plant_labels(systems) -> tuple[str, ...]:
    """Plant names from the systems' ``name``: python-control's default names ``sys[3]`` (also as
    ``sys[3]$copy`` and the like) are nobody's choice and become ``plant1``, ...; () when no system
    was named, and when the names would repeat (each plant needs its own)."""
    names = []
    for s in systems:
        name = str(getattr(s, "name", "") or "")
        names.append(None if not name or re.match(r"sys\[\d*\]", name) else name)
    if all(n is None for n in names):
        return ()
    out = tuple(n or f"plant{i + 1}" for i, n in enumerate(names))
    return out if len(set(out)) == len(out) else ()


# ---------------------------------------------------------------------------------------------- entry
def _format_of(path, fmt: str | None) -> str:
    if fmt is not None:
        if fmt not in FORMATS:
            raise ValidationError(f"unknown FRD format {fmt!r}; expected one of {', '.join(FORMATS)}")
        return fmt
    suffix = Path(path).suffix.lower()
    if suffix not in _SUFFIX_FORMAT:
        raise ValidationError(
            f"{path}: cannot tell the format from the suffix {suffix!r} "
            f"(use .csv, .npz, .mat, .pkl or pass fmt)"
        )
    return _SUFFIX_FORMAT[suffix]


def _stack(parts: Sequence[tuple[str, FRD]]) -> FRD:
    """Stack single-file FRDs as plants; grids and channel sets must agree."""
    src0, first = parts[0]
    responses = [first.response]
    stds = [first.std]
    plant_names = list(first.plant_names)
    for src, frd in parts[1:]:
        if not math.isclose(frd.Ts, first.Ts, rel_tol=1e-12):
            raise ValidationError(f"{src}: Ts {frd.Ts:g} s differs from {src0} ({first.Ts:g} s)")
        if frd.omega.size != first.omega.size:
            raise ValidationError(
                f"{src}: {frd.omega.size} frequencies, but {src0} has {first.omega.size}; grids must be equal"
            )
        off = ~np.isclose(frd.omega, first.omega, rtol=_GRID_RTOL, atol=0)
        if off.any():
            k = int(np.argmax(off))
            raise ValidationError(
                f"{src}: frequency {k + 1} ({hz(frd.freq_hz[k], 10)} Hz) differs from {src0} "
                f"({hz(first.freq_hz[k], 10)} Hz); grids must be equal"
            )
        if set(frd.channel_names) != set(first.channel_names):
            raise ValidationError(
                f"{src}: channels ({', '.join(frd.channel_names)}) differ from those of {src0} "
                f"({', '.join(first.channel_names)})"
            )
        if frd.has_std != first.has_std:
            with_, without = (src, src0) if frd.has_std else (src0, src)
            raise ValidationError(f"{with_}: carries a std and {without} does not; give a std for every plant or "
                                  "for none")
        sel = frd.select(channels=first.channel_names)
        responses.append(sel.response)
        stds.append(sel.std)
        plant_names.extend(frd.plant_names)
    if len(set(plant_names)) != len(plant_names):
        plant_names = [f"plant{i + 1}" for i in range(len(plant_names))]
    std = np.concatenate(stds) if first.has_std else None
    return FRD(first.omega, np.concatenate(responses), first.Ts, tuple(plant_names), first.channel_names, std=std)


def read_frd(
    source,
    *,
    Ts: float | None = None,
    fmt: str | None = None,
    channels: Iterable[str] | None = None,
    plant_names: Iterable[str] | None = None,
    allow_pickle: bool = False,
) -> FRD:
    """Measured frequency responses of one or more plants, from files or Python objects.

    Parameters
    ----------
    source : path, sequence of paths, FRD, or python-control FrequencyResponseData (or a list of them)
        Files are stacked as plants in the order given (CSV: one file per plant; the other formats may
        hold several). Conventions are in the module docstring.
    Ts : float, optional
        Sampling time in s. Required for CSV and for files and objects without one; checked against
        the files' own ``Ts`` otherwise.
    fmt : {"csv", "npz", "mat", "pickle"}, optional
        Format of every file; by default from each suffix (``.csv``/``.txt``, ``.npz``, ``.mat``,
        ``.pkl``/``.pickle``).
    channels : sequence of str, optional
        Channel names to keep, in this order (e.g. ``("vcm", "pzt")``).
    plant_names : sequence of str, optional
        Names replacing the files' plant names, one per plant.
    allow_pickle : bool
        Read pickle files (``.pkl``, ``.pickle``, ``fmt="pickle"``). Unpickling runs code from the file,
        so without it a pickle is refused in one line (:data:`PICKLE_REFUSED`); pass it for files you
        trust only, as ``np.load(allow_pickle=True)``.

    Returns
    -------
    FRD
        ``omega`` in rad/s, ``response`` (plants, channels, N).
    """
    if isinstance(source, (str, os.PathLike)):
        paths = [source]
    elif isinstance(source, FRD) or hasattr(source, "frdata"):
        paths = None
    else:
        items = list(source)
        if not items:
            raise ValidationError("read_frd: no files given")
        paths = items if all(isinstance(p, (str, os.PathLike)) for p in items) else None
    if paths is None:
        frd, src = _from_objects(source, Ts, "python object"), "python object"
    else:
        refuse_repeated_files(paths)
        readers = {"csv": read_csv, "npz": read_npz, "mat": read_mat,
                   "pickle": lambda p, Ts: read_pickle(p, Ts=Ts, allow_pickle=allow_pickle)}
        parts = [(str(p), readers[_format_of(p, fmt)](p, Ts=Ts)) for p in paths]
        frd, src = _stack(parts), ", ".join(s for s, _ in parts)
    if channels is not None:
        channels = list(channels)
        missing = [c for c in channels if c not in frd.channel_names]
        if missing:
            raise ValidationError(
                f"{src}: no channel {missing[0]!r}; the data has {', '.join(frd.channel_names)}"
            )
        frd = frd.select(channels=channels)
    if plant_names is not None:
        names = tuple(plant_names)
        if len(names) != frd.n_plants:
            raise ValidationError(f"{src}: {len(names)} plant names for {frd.n_plants} plants")
        frd = FRD(frd.omega, frd.response, frd.Ts, names, frd.channel_names, std=frd.std)
    return frd
