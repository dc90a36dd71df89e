"""Drives of a fleet: the benchmark's two modal plants with each unit's own parameters, their JSON file
format ``frdsynth.drive/1``, and a seeded manufacturing-variation model that generates populations.

A drive's plants are built exactly as SPEC sections 2 and 3 build a case's: VCM
P_cv(s) = gain sum_i kappa_i / (s^2 + 2 damping_i w_i s + w_i^2), w_i = 2 pi freq_hz_i, mode 1 the rigid
body (0 Hz, damping 0); PZT the same sum normalised to DC gain 1 (divided by |sum_i kappa_i / w_i^2|),
times its gain. The multi-rate filters F_m are the benchmark's. A drive stores its values after any
temperature scaling, so the file alone defines its plants. Every :mod:`frdsynth.hdd` function that takes
a benchmark case takes a drive too (:class:`frdsynth.hdd.plants.PlantUnit`).
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import ValidationError
from ..frd import FRD
from . import params as P
from .lifting import benchmark_frd
from .params import TEMPERATURES
from .plants import Case, ModalPlant, resolve_cases
from ..io.files import atomic_write_text, read_text

FORMAT = "frdsynth.drive/1"
N_VCM_MODES = P.VCM_FREQ_HZ.size  # 16, mode 1 the rigid body
N_PZT_MODES = P.PZT_FREQ_HZ.size  # 8
_ID = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,63}\Z")  # safe as a file name
_ACTUATOR_KEYS = ("gain", "freq_hz", "kappa", "damping")


@dataclass(frozen=True, eq=False)
class Actuator:
    """The modes of one actuator of a drive.

    ``gain``: Kp of the VCM (m/s^2 per unit input) or the PZT's DC gain; ``freq_hz`` (Hz), ``kappa``
    (modal constants), ``damping`` (damping ratios), each shape (modes,). Arrays are stored read-only;
    :class:`Drive` checks the values.
    """

    gain: float
    freq_hz: np.ndarray
    kappa: np.ndarray
    damping: np.ndarray

    def __post_init__(self) -> None:
        try:
            object.__setattr__(self, "gain", float(self.gain))
            for name in _ACTUATOR_KEYS[1:]:
                a = np.array(getattr(self, name), dtype=float)
                a.setflags(write=False)
                object.__setattr__(self, name, a)
        except (TypeError, ValueError):
            raise ValidationError("an actuator's gain, freq_hz, kappa and damping must be numbers") from None

    def _key(self) -> tuple:
        return (self.gain, self.freq_hz.tobytes(), self.kappa.tobytes(), self.damping.tobytes())

    def to_dict(self) -> dict:
        return {"gain": self.gain, "freq_hz": self.freq_hz.tolist(), "kappa": self.kappa.tolist(),
                "damping": self.damping.tolist()}


def _check_actuator(channel: str, act: Actuator, n_modes: int, *, rigid_body: bool) -> None:
    if not (math.isfinite(act.gain) and act.gain > 0):
        raise ValidationError(f"{channel}.gain must be a positive number (got {act.gain!r})")
    for name in _ACTUATOR_KEYS[1:]:
        a = getattr(act, name)
        if a.shape != (n_modes,):
            raise ValidationError(f"{channel}.{name} must have {n_modes} values (got shape {a.shape})")
        if not np.all(np.isfinite(a)):
            raise ValidationError(f"{channel}.{name} contains NaN or inf")
    first = 1 if rigid_body else 0
    if rigid_body:
        if act.freq_hz[0] != 0 or act.damping[0] != 0:
            raise ValidationError(f"{channel}: mode 1 is the rigid body: freq_hz[0] and damping[0] must be 0")
        if not act.kappa[0] > 0:
            raise ValidationError(f"{channel}.kappa[0] (the rigid body) must be positive")
    for name in ("freq_hz", "damping"):
        a = getattr(act, name)[first:]
        if np.any(a <= 0):
            i = int(np.argmax(a <= 0)) + first
            raise ValidationError(f"{channel}.{name}[{i}] must be positive (got {a[i - first]:g})")


@dataclass(frozen=True, eq=False)
class Drive:
    """One drive: its id, VCM and PZT modes (after temperature scaling) and optional temperature corner.

    Equal (and hashing equal) when every value is; usable wherever :mod:`frdsynth.hdd` takes a case.

    Parameters
    ----------
    id : str
        File-name-safe, e.g. ``"drive-0007"``; also the plant name in FRDs and results.
    vcm, pzt : Actuator
        16 VCM modes (mode 1 the rigid body: 0 Hz, damping 0) and 8 PZT modes.
    corner : {"LT", "RT", "HT"} or None
        The temperature corner its values were scaled to, metadata only.
    """

    id: str
    vcm: Actuator
    pzt: Actuator
    corner: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not _ID.match(self.id):
            raise ValidationError(
                f"id must be 1-64 letters, digits, '-', '_' or '.', not starting with a symbol (got {self.id!r})")
        if self.corner is not None and self.corner not in TEMPERATURES:
            raise ValidationError(f"corner must be LT, RT or HT (got {self.corner!r})")
        for channel, n, rigid in (("vcm", N_VCM_MODES, True), ("pzt", N_PZT_MODES, False)):
            act = getattr(self, channel)
            if not isinstance(act, Actuator):
                raise ValidationError(f"{channel} must be an Actuator")
            _check_actuator(channel, act, n, rigid_body=rigid)
        if not np.sum(self.pzt.kappa / (2 * np.pi * self.pzt.freq_hz) ** 2) != 0:
            raise ValidationError("pzt: the DC gain sum kappa_i / w_i^2 is zero, so it cannot be normalised")

    # ------------------------------------------------------------ identity
    def _key(self) -> tuple:
        return (self.id, self.corner, self.vcm._key(), self.pzt._key())

    def __eq__(self, other) -> bool:
        return isinstance(other, Drive) and self._key() == other._key()

    def __hash__(self) -> int:
        return hash(self._key())

    # ------------------------------------------------------------ what frdsynth.hdd reads of a case
    @property
    def name(self) -> str:
        return self.id

    @property
    def number(self) -> int | None:
        """The number at the end of the id (``drive-0007`` -> 7), or None: for code that prints
        ``Case.number``."""
        m = re.search(r"(\d+)\Z", self.id)
        return int(m.group(1)) if m else None

    @property
    def temperature(self) -> str | None:
        """The temperature corner (as ``Case.temperature``), or None."""
        return self.corner

    @property
    def pzt_gain(self) -> float:
        """The PZT's DC gain (as ``Case.pzt_gain``)."""
        return self.pzt.gain

    def vcm_plant(self) -> ModalPlant:
        """P_cv: gain sum kappa_i / (s^2 + 2 damping_i w_i s + w_i^2) (SPEC section 2)."""
        v = self.vcm
        return ModalPlant(2 * np.pi * v.freq_hz, v.damping.copy(), v.gain * v.kappa)

    def pzt_plant(self) -> ModalPlant:
        """P_cp: the modal sum normalised to DC gain 1, times the gain (SPEC section 3)."""
        p = self.pzt
        w = 2 * np.pi * p.freq_hz
        dc = abs(np.sum(p.kappa / w**2))
        return ModalPlant(w, p.damping.copy(), p.gain * p.kappa / dc)

    # ------------------------------------------------------------ JSON
    def to_dict(self) -> dict:
        """The ``frdsynth.drive/1`` dictionary (key "corner" only when set)."""
        d = {"format": FORMAT, "id": self.id, "vcm": self.vcm.to_dict(), "pzt": self.pzt.to_dict()}
        if self.corner is not None:
            d["corner"] = self.corner
        return d

    @classmethod
    def from_dict(cls, d, *, src: str | None = None) -> Drive:
        """Parse a ``frdsynth.drive/1`` dictionary; any malformation is a one-line ``ValidationError``
        naming the field, prefixed with ``src`` (e.g. the file name) when given."""
        try:
            return cls._parse(d)
        except ValidationError as exc:
            if src is None:
                raise
            raise ValidationError(f"{src}: {exc}") from None

    @classmethod
    def _parse(cls, d) -> Drive:
        if not isinstance(d, dict):
            raise ValidationError("a drive must be a JSON object")
        _check_keys(d, ("format", "id", "vcm", "pzt"), ("corner",), "")
        if d["format"] != FORMAT:
            raise ValidationError(f"format must be {FORMAT!r} (got {d['format']!r})")
        if not isinstance(d["id"], str):
            raise ValidationError("id must be a string")
        corner = d.get("corner")
        if corner is not None and not isinstance(corner, str):
            raise ValidationError("corner must be a string (LT, RT or HT)")
        acts = [_parse_actuator(d[ch], ch, n) for ch, n in (("vcm", N_VCM_MODES), ("pzt", N_PZT_MODES))]
        return cls(d["id"], acts[0], acts[1], corner)


def _check_keys(d: dict, required, optional, where: str) -> None:
    for k in required:
        if k not in d:
            raise ValidationError(f"missing field '{where}{k}'")
    for k in d:
        if k not in required and k not in optional:
            raise ValidationError(f"unknown field '{where}{k}'")


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _parse_actuator(d, channel: str, n_modes: int) -> Actuator:
    if not isinstance(d, dict):
        raise ValidationError(f"{channel} must be an object with {', '.join(_ACTUATOR_KEYS)}")
    _check_keys(d, _ACTUATOR_KEYS, (), f"{channel}.")
    if not _is_number(d["gain"]):
        raise ValidationError(f"{channel}.gain must be a number")
    arrays = []
    for name in _ACTUATOR_KEYS[1:]:
        v = d[name]
        if not (isinstance(v, list) and len(v) == n_modes and all(_is_number(x) for x in v)):
            raise ValidationError(f"{channel}.{name} must be a list of {n_modes} numbers")
        arrays.append(v)
    return Actuator(d["gain"], *arrays)


def is_id(name) -> bool:
    """True when ``name`` can be a drive's (or a strategy's) id: 1-64 letters, digits, '-', '_' or '.', not
    starting with a symbol (safe as a file name)."""
    return isinstance(name, str) and bool(_ID.match(name))


def save_drive(drive: Drive, path) -> None:
    """Write ``drive`` as ``frdsynth.drive/1`` JSON to ``path``, atomically."""
    atomic_write_text(path, json.dumps(drive.to_dict(), indent=1) + "\n")


def load_drive(path) -> Drive:
    """Read a ``frdsynth.drive/1`` file; errors are one line naming the file and the field."""
    text = read_text(path, "drive file")
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValidationError(f"{path}: not valid JSON ({exc.msg}, line {exc.lineno})") from None
    return Drive.from_dict(d, src=str(path))


def drive_id(k: int) -> str:
    """The id of drive ``k`` of a population: ``drive-0007`` (4 digits, more from 10000 on)."""
    return f"drive-{int(k):04d}"


def drive_path(directory, drive) -> Path:
    """``DIRECTORY/drives/<id>.json`` for a drive id, a :class:`Drive` or a population index ``k``."""
    if isinstance(drive, Drive):
        name = drive.id
    elif isinstance(drive, (int, np.integer)) and not isinstance(drive, bool):
        name = drive_id(drive)
    else:
        name = drive
    if not isinstance(name, str) or not _ID.match(name):
        raise ValidationError(f"not a drive id: {name!r}")
    return Path(directory) / "drives" / f"{name}.json"


def case_drive(case) -> Drive:
    """The drive equal to a benchmark case (number 1..9 or :class:`Case`), id ``case1``..``case9``."""
    (c,) = resolve_cases([case])
    if not isinstance(c, Case):
        raise ValidationError(f"expected a benchmark case, got {c!r}")
    t = c.scaling
    vcm = Actuator(P.VCM_KP, P.VCM_FREQ_HZ * t.vcm_freq, P.VCM_KAPPA, P.VCM_ZETA * t.vcm_zeta)
    pzt = Actuator(c.pzt_gain, P.PZT_FREQ_HZ * t.pzt_freq, P.PZT_KAPPA, P.PZT_ZETA * t.pzt_zeta)
    return Drive(c.name, vcm, pzt, c.temperature)


def drive_frd(drives, omega, *, intersample: int = 1) -> FRD:
    """Slow-rate FRD of ``drives`` on ``omega`` (rad/s): :func:`frdsynth.hdd.benchmark_frd` of them,
    shape (drives, 2, N), plants named by the drive ids; ``intersample``: the positions between the
    samples it carries as outputs (:func:`frdsynth.hdd.lifting.fast_offsets`)."""
    drives = list(drives)
    if not drives:
        raise ValidationError("no drives given")
    return benchmark_frd(omega, drives, intersample=intersample)


# ---------------------------------------------------------------- manufacturing variation
@dataclass(frozen=True)
class PopulationModel:
    """Seeded manufacturing variation around the benchmark's nominal (RT, gain 1) drive.

    Every varied quantity is the nominal value times an independent log-normal factor exp(sigma z),
    z ~ N(0, 1) truncated to |z| <= ``truncate`` (redrawn beyond: units that far out fail the factory
    test), so signs never flip and the median is the nominal value. With the default truncation at 3,
    the standard deviation of log(factor) is 0.98658 sigma.

    Parameters
    ----------
    freq_sigma : float
        Each resonance frequency (VCM modes 2..16, all 8 PZT modes), independently per mode; default
        0.02 (2 %).
    damping_sigma : float
        Each resonance's damping ratio; default 0.15.
    kappa_sigma : float
        Each modal constant (not the VCM rigid body's, whose variation is the VCM gain's); default 0.05.
        The PZT is normalised to DC gain 1 after it, as in SPEC section 3.
    vcm_gain_sigma : float
        The VCM gain Kp; default 0.03.
    pzt_gain_sigma : float
        The PZT's DC gain g; default 0.05 (the benchmark's 0.95 and 1.05 are +-1 sigma; the range is
        0.86-1.16).
    corners : tuple of {"LT", "RT", "HT"}
        The temperature corner of each drive, drawn uniformly from these; its SPEC section 4 scaling of
        the frequencies and damping ratios (not the rigid body) is applied on top of the variation.
    truncate : float
        Truncation of every z, in standard deviations (> 0; ``inf``: none).

    The rigid body keeps 0 Hz, damping 0 and kappa 1. Drive k of a population is generated from
    ``numpy.random.default_rng([seed, k])`` alone: the corner, then one vector of z for the VCM gain,
    the 15 VCM frequencies, 15 dampings, 15 kappas, the PZT gain, 8 frequencies, 8 dampings, 8 kappas.
    """

    freq_sigma: float = 0.02
    damping_sigma: float = 0.15
    kappa_sigma: float = 0.05
    vcm_gain_sigma: float = 0.03
    pzt_gain_sigma: float = 0.05
    corners: tuple[str, ...] = ("LT", "RT", "HT")
    truncate: float = 3.0

    def __post_init__(self) -> None:
        for name in ("freq_sigma", "damping_sigma", "kappa_sigma", "vcm_gain_sigma", "pzt_gain_sigma"):
            v = getattr(self, name)
            if not (_is_number(v) and math.isfinite(v) and 0 <= v <= 0.5):
                raise ValidationError(f"PopulationModel.{name} must be a number in [0, 0.5] (got {v!r})")
        corners = tuple(self.corners)
        if not corners or any(c not in TEMPERATURES for c in corners):
            raise ValidationError(f"PopulationModel.corners must be some of LT, RT, HT (got {self.corners!r})")
        object.__setattr__(self, "corners", corners)
        if not (_is_number(self.truncate) and self.truncate > 0):
            raise ValidationError(f"PopulationModel.truncate must be positive (got {self.truncate!r})")


def _truncated_normal(rng: np.random.Generator, size: int, clip: float) -> np.ndarray:
    """Standard normal draws truncated to |z| <= clip by redrawing, shape (size,)."""
    z = rng.standard_normal(size)
    bad = np.abs(z) > clip
    while bad.any():
        z[bad] = rng.standard_normal(int(bad.sum()))
        bad = np.abs(z) > clip
    return z


def generate_drive(k: int, seed: int, model: PopulationModel | None = None) -> Drive:
    """Drive ``k`` of the population ``seed`` (see :class:`PopulationModel`); depends on (seed, k) only."""
    m = PopulationModel() if model is None else model
    k, seed = _index(k, "k"), _index(seed, "seed")
    rng = np.random.default_rng([seed, k])
    corner = m.corners[int(rng.integers(len(m.corners)))]
    t = TEMPERATURES[corner]
    nv, npz = N_VCM_MODES - 1, N_PZT_MODES
    sigma = np.concatenate([
        [m.vcm_gain_sigma], np.repeat([m.freq_sigma, m.damping_sigma, m.kappa_sigma], nv),
        [m.pzt_gain_sigma], np.repeat([m.freq_sigma, m.damping_sigma, m.kappa_sigma], npz),
    ])
    f = np.exp(sigma * _truncated_normal(rng, sigma.size, m.truncate))
    vf, vz, vk = f[1:1 + 3 * nv].reshape(3, nv)
    pf, pz, pk = f[2 + 3 * nv:].reshape(3, npz)
    one = np.ones(1)
    vcm = Actuator(
        P.VCM_KP * f[0],
        P.VCM_FREQ_HZ * np.concatenate([one, vf * t.vcm_freq]),
        P.VCM_KAPPA * np.concatenate([one, vk]),
        P.VCM_ZETA * np.concatenate([one, vz * t.vcm_zeta]),
    )
    pzt = Actuator(f[1 + 3 * nv], P.PZT_FREQ_HZ * pf * t.pzt_freq, P.PZT_KAPPA * pk,
                   P.PZT_ZETA * pz * t.pzt_zeta)
    return Drive(drive_id(k), vcm, pzt, corner)


def generate(n: int, seed: int, model: PopulationModel | None = None) -> list[Drive]:
    """The first ``n`` drives (ids ``drive-0000``...) of the population ``seed``: deterministic, and the
    population of n is the prefix of any larger one."""
    n = _index(n, "n")
    m = PopulationModel() if model is None else model
    return [generate_drive(k, seed, m) for k in range(n)]


def _index(v, what: str) -> int:
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 0:
        raise ValidationError(f"{what} must be a non-negative integer (got {v!r})")
    return int(v)
