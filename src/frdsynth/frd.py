"""Frequency response data (FRD) of several plants with several actuator channels, one output.

The ground floor of frdsynth: imports nothing else of the package but its errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError
from .formatting import hz


def _check_grid(omega: np.ndarray, Ts: float, *, what: str = "omega") -> None:
    if omega.ndim != 1 or omega.size < 2:
        raise ValidationError(f"{what} must be a 1-D array of at least 2 frequencies")
    if not np.all(np.isfinite(omega)):
        raise ValidationError(f"{what} contains NaN or inf")
    if np.any(np.diff(omega) <= 0):
        k = int(np.argmax(np.diff(omega) <= 0))
        raise ValidationError(f"{what} is not strictly increasing (at index {k + 1})")
    if omega[0] <= 0:
        raise ValidationError(f"{what} must be positive (got {omega[0]:g} rad/s)")
    nyq = np.pi / Ts
    if omega[-1] > nyq * (1 + 1e-12):
        raise ValidationError(
            f"{what} exceeds the Nyquist frequency {hz(nyq / (2 * np.pi), 6)} Hz "
            f"(highest {hz(omega[-1] / (2 * np.pi), 6)} Hz)"
        )


@dataclass(frozen=True)
class FRD:
    """Discrete-time frequency responses of ``plants`` MISO plants.

    Parameters
    ----------
    omega : (N,) float
        Frequencies in rad/s, strictly increasing, in (0, pi/Ts].
    response : (plants, channels, N) complex
        ``response[i, j, k]`` is the response of plant i from actuator j to the output at
        ``z = exp(1j * omega[k] * Ts)``.
    Ts : float
        Sampling time in s.
    plant_names, channel_names : tuple of str
        Labels; defaults ``plant1``..., ``u1``...
    std : (plants, channels, N) float, optional
        Standard deviation of each measured response value (of the complex value: E|G - G_true|^2 =
        std^2), e.g. from the period-to-period spread of an identification (:mod:`frdsynth.identify`).
        ``None`` when the data carry no uncertainty. Non-negative and finite.
    extrapolated : (N,) bool, optional
        True at points that are no measurement but a model's extrapolation beyond the data (below the
        lowest measured frequency, or between the highest and Nyquist: :mod:`frdsynth.verify.extrapolation`),
        which a design may constrain but nothing may count as measured evidence. ``None``: every point is
        what the FRD's source says it is (measured, or a model's).
    outputs : dict of str -> (plants, channels, N) complex, optional
        Performance outputs besides the measured one: ``outputs[name][i, j, k]`` is the response of plant
        i from actuator j to the output ``name``, which the disturbances reach as they reach the measured
        output (z = d + sum_j G_zj u_j while the loop feeds back y = d + sum_j G_j u_j). An H2 term names
        one (:attr:`frdsynth.spec.H2Term.output`) to weigh that output's variance instead of the measured
        one's: the benchmark's position between the samples (:func:`frdsynth.hdd.benchmark_frd`). A model
        gives them; files carry none.
    """

    omega: np.ndarray
    response: np.ndarray
    Ts: float
    plant_names: tuple[str, ...] = field(default=())
    channel_names: tuple[str, ...] = field(default=())
    std: np.ndarray | None = field(default=None, compare=False)
    extrapolated: np.ndarray | None = field(default=None, compare=False)
    outputs: dict | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        omega = np.ascontiguousarray(self.omega, dtype=float)
        resp = np.asarray(self.response)
        if resp.ndim == 1:
            resp = resp[None, None, :]
        elif resp.ndim == 2:
            resp = resp[:, None, :]
        resp = np.ascontiguousarray(resp, dtype=complex)
        if not (np.isfinite(self.Ts) and self.Ts > 0):
            raise ValidationError(f"Ts must be a positive number of seconds (got {self.Ts!r})")
        _check_grid(omega, self.Ts)
        if resp.ndim != 3 or resp.shape[2] != omega.size:
            raise ValidationError(
                f"response must have shape (plants, channels, {omega.size}); got {resp.shape}"
            )
        if not np.all(np.isfinite(resp)):
            i, j, k = np.argwhere(~np.isfinite(resp))[0]
            raise ValidationError(
                f"response contains NaN or inf (plant {i + 1}, channel {j + 1}, "
                f"{hz(omega[k] / (2 * np.pi), 6)} Hz)"
            )
        plants = self.plant_names or tuple(f"plant{i + 1}" for i in range(resp.shape[0]))
        channels = self.channel_names or tuple(f"u{j + 1}" for j in range(resp.shape[1]))
        if len(plants) != resp.shape[0]:
            raise ValidationError(f"{len(plants)} plant names for {resp.shape[0]} plants")
        if len(channels) != resp.shape[1]:
            raise ValidationError(f"{len(channels)} channel names for {resp.shape[1]} channels")
        if len(set(channels)) != len(channels):
            raise ValidationError(f"channel names must be unique: {channels}")
        if self.std is not None:
            std = np.ascontiguousarray(self.std, dtype=float)
            if std.shape != resp.shape:
                raise ValidationError(f"std must have the shape of response {resp.shape}; got {std.shape}")
            if not np.all(np.isfinite(std)) or np.any(std < 0):
                raise ValidationError("std must be finite and non-negative")
            std.setflags(write=False)
            object.__setattr__(self, "std", std)
        if self.extrapolated is not None:
            ext = np.asarray(self.extrapolated, dtype=bool)
            if ext.shape != omega.shape:
                raise ValidationError(f"extrapolated must be one flag per frequency ({omega.size}); got {ext.shape}")
            ext = ext.copy() if ext.any() else None
            if ext is not None:
                ext.setflags(write=False)
            object.__setattr__(self, "extrapolated", ext)
        if self.outputs:
            outs = {}
            for name, g in self.outputs.items():
                g = np.ascontiguousarray(g, dtype=complex)
                if g.shape != resp.shape:
                    raise ValidationError(f"output {name!r} must have the shape of response {resp.shape}; got {g.shape}")
                if not np.all(np.isfinite(g)):
                    raise ValidationError(f"output {name!r} contains NaN or inf")
                g.setflags(write=False)
                outs[str(name)] = g
            object.__setattr__(self, "outputs", outs)
        else:
            object.__setattr__(self, "outputs", None)
        omega.setflags(write=False)
        resp.setflags(write=False)
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "response", resp)
        object.__setattr__(self, "Ts", float(self.Ts))
        object.__setattr__(self, "plant_names", tuple(plants))
        object.__setattr__(self, "channel_names", tuple(channels))

    # ------------------------------------------------------------------ views
    @property
    def n_plants(self) -> int:
        return self.response.shape[0]

    @property
    def n_channels(self) -> int:
        return self.response.shape[1]

    @property
    def freq_hz(self) -> np.ndarray:
        """Frequencies in Hz."""
        return self.omega / (2 * np.pi)

    @property
    def z(self) -> np.ndarray:
        """Points of the unit circle ``exp(1j*omega*Ts)``, shape (N,)."""
        return np.exp(1j * self.omega * self.Ts)

    @property
    def has_std(self) -> bool:
        """True when the data carry a standard deviation per point (:attr:`std`)."""
        return self.std is not None

    @property
    def is_extrapolated(self) -> np.ndarray:
        """(N,) bool: the points that are a model's extrapolation beyond the data (:attr:`extrapolated`)."""
        return np.zeros(self.omega.size, bool) if self.extrapolated is None else self.extrapolated

    @property
    def n_extrapolated(self) -> int:
        return int(self.is_extrapolated.sum())

    def without_extrapolated(self) -> "FRD":
        """The points that are not extrapolated (this FRD when there are none)."""
        return self if self.extrapolated is None else self.at(np.flatnonzero(~self.extrapolated))

    def merged(self, other: "FRD") -> "FRD":
        """The points of this FRD and of ``other`` (same Ts, plants and channels; no common frequency), in
        order of frequency, with their std (zero at the points of one that carries none, when the other
        does) and their extrapolated flags."""
        if (abs(other.Ts - self.Ts) > 1e-12 * self.Ts or other.plant_names != self.plant_names
                or other.channel_names != self.channel_names):
            raise ValidationError("FRDs merged must have the same Ts, plants and channels")
        omega = np.concatenate([self.omega, other.omega])
        order = np.argsort(omega, kind="stable")
        if np.any(np.diff(omega[order]) <= 0):
            raise ValidationError("FRDs merged must not share a frequency")
        if set(self.outputs or ()) != set(other.outputs or ()):
            raise ValidationError("FRDs merged must have the same performance outputs")
        outputs = {k: np.concatenate([self.outputs[k], other.outputs[k]], axis=2)[:, :, order]
                   for k in self.outputs or ()}
        std = None
        if self.std is not None or other.std is not None:
            std = np.concatenate([np.zeros(f.response.shape) if f.std is None else f.std for f in (self, other)],
                                 axis=2)[:, :, order]
        return FRD(omega[order], np.concatenate([self.response, other.response], axis=2)[:, :, order], self.Ts,
                   self.plant_names, self.channel_names, std=std,
                   extrapolated=np.concatenate([self.is_extrapolated, other.is_extrapolated])[order],
                   outputs=outputs)

    def channel_index(self, name: str) -> int:
        try:
            return self.channel_names.index(name)
        except ValueError:
            raise ValidationError(
                f"unknown channel {name!r}; the data has {', '.join(self.channel_names)}"
            ) from None

    def select(self, *, plants=None, channels=None) -> "FRD":
        """A sub-FRD with the given plant indices and/or channel names."""
        p_idx = list(range(self.n_plants)) if plants is None else list(plants)
        c_idx = (
            list(range(self.n_channels))
            if channels is None
            else [self.channel_index(c) if isinstance(c, str) else int(c) for c in channels]
        )
        ix = np.ix_(p_idx, c_idx, np.arange(self.omega.size))
        return FRD(
            self.omega,
            self.response[ix],
            self.Ts,
            tuple(self.plant_names[i] for i in p_idx),
            tuple(self.channel_names[j] for j in c_idx),
            std=None if self.std is None else self.std[ix],
            extrapolated=self.extrapolated,
            outputs=None if self.outputs is None else {k: g[ix] for k, g in self.outputs.items()},
        )

    def at(self, index) -> "FRD":
        """The sub-FRD at the frequency indices ``index`` (strictly increasing), std included."""
        idx = np.asarray(index, dtype=int)
        return FRD(self.omega[idx], self.response[:, :, idx], self.Ts, self.plant_names, self.channel_names,
                   std=None if self.std is None else self.std[:, :, idx],
                   extrapolated=None if self.extrapolated is None else self.extrapolated[idx],
                   outputs=None if self.outputs is None else {k: g[:, :, idx] for k, g in self.outputs.items()})

    # ------------------------------------------------------------ interop
    def to_control(self) -> list:
        """One python-control ``FrequencyResponseData`` (1 output x channels) per plant."""
        import control

        out = []
        for i in range(self.n_plants):
            data = self.response[i][None, :, :]
            out.append(control.FrequencyResponseData(data, self.omega, dt=self.Ts))
        return out

    @classmethod
    def from_control(cls, systems, *, Ts: float | None = None, plant_names=(), channel_names=()) -> "FRD":
        """Build from python-control ``FrequencyResponseData`` objects (1 output each), one per plant."""
        if not isinstance(systems, (list, tuple)):
            systems = [systems]
        if not systems:
            raise ValidationError("no FrequencyResponseData given")
        omega = np.asarray(systems[0].omega, dtype=float)
        resp = []
        for n, s in enumerate(systems):
            data = np.asarray(s.frdata if hasattr(s, "frdata") else s.fresp)
            if data.ndim != 3 or data.shape[0] != 1:
                raise ValidationError(f"plant {n + 1}: expected one output, got data of shape {data.shape}")
            if not np.array_equal(np.asarray(s.omega, dtype=float), omega):
                raise ValidationError(f"plant {n + 1}: frequency grid differs from plant 1")
            resp.append(data[0])
        dt = Ts
        if dt is None:
            dt = systems[0].dt
            if dt in (None, True, 0):
                raise ValidationError("the FRD objects carry no sampling time; pass Ts")
        return cls(omega, np.stack(resp), float(dt), tuple(plant_names), tuple(channel_names))


@dataclass(frozen=True)
class Spectrum:
    """A disturbance amplitude spectrum on an FRD grid, in design units.

    ``magnitude[i, k]`` is |D| for plant i at ``omega[k]`` such that the disturbance is white noise of
    unit variance at Ts filtered by D. Shape (plants, N) or (1, N) when common to all plants.
    """

    omega: np.ndarray
    magnitude: np.ndarray
    name: str = "d"

    def __post_init__(self) -> None:
        omega = np.asarray(self.omega, dtype=float)
        mag = np.asarray(self.magnitude)
        if np.iscomplexobj(mag):
            mag = np.abs(mag)
        mag = np.atleast_2d(np.asarray(mag, dtype=float))
        if mag.shape[-1] != omega.size:
            raise ValidationError(
                f"spectrum {self.name!r}: {mag.shape[-1]} values for {omega.size} frequencies"
            )
        if not np.all(np.isfinite(mag)) or np.any(mag < 0):
            raise ValidationError(f"spectrum {self.name!r} must be finite and non-negative")
        object.__setattr__(self, "omega", omega)
        object.__setattr__(self, "magnitude", mag)

    def for_plants(self, n_plants: int) -> np.ndarray:
        """Magnitudes broadcast to (n_plants, N)."""
        if self.magnitude.shape[0] == 1:
            return np.broadcast_to(self.magnitude, (n_plants, self.omega.size))
        if self.magnitude.shape[0] != n_plants:
            raise ValidationError(
                f"spectrum {self.name!r} has {self.magnitude.shape[0]} plants, the data {n_plants}"
            )
        return self.magnitude
