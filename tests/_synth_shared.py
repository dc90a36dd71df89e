"""Small random synthesis instances (shared by the synthesis tests)."""

from __future__ import annotations

import numpy as np

from frdsynth.frd import FRD, Spectrum
from frdsynth.parametrization import Parametrization
from frdsynth.spec import H2Constraint, H2Term, HinfConstraint, Spec, Weight

TS = 1e-3


def random_plants(n_plants: int, n_freq: int, *, channels=("a", "b"), seed: int = 0, rigid: bool = False,
                  omega=None):
    """Stable discrete plants k (1 - p)^2 / (1 - p z^-1)^2 per channel with spread gains and poles; with
    ``rigid`` the first channel is a double integrator 0.05 z^-1 / (1 - z^-1)^2 (poles at z = 1)."""
    rng = np.random.default_rng(seed)
    if omega is None:
        omega = np.linspace(0.02, 1.0, n_freq) * np.pi / TS
    zi = np.exp(-1j * omega * TS)
    resp = np.zeros((n_plants, len(channels), n_freq), complex)
    for i in range(n_plants):
        for j in range(len(channels)):
            k = (1.0 + 0.5 * j) * (1 + 0.1 * rng.standard_normal())
            p = 0.6 + 0.2 * j + 0.05 * rng.random()
            resp[i, j] = k * (1 - p) ** 2 / (1 - p * zi) ** 2
            if rigid and j == 0:
                resp[i, j] = 0.05 * (1 + 0.05 * rng.standard_normal()) * zi / (1 - zi) ** 2
    return FRD(omega, resp, TS, channel_names=channels)


def small_problem(n_plants=3, n_freq=30, *, rigid=False, order=4, seed=0, with_h2=True):
    frd = random_plants(n_plants, n_freq, seed=seed, rigid=rigid)
    spectra = {
        "lowpass": Spectrum(frd.omega, 1.0 / np.abs(1 + 1j * frd.omega / (0.1 * np.pi / TS))[None, :], "lowpass"),
        "flat": Spectrum(frd.omega, np.full((1, n_freq), 0.3), "flat"),
    }
    spec = Spec(
        hinf=(HinfConstraint("S", Weight.bound(2.0)), HinfConstraint("S", Weight.bound(3.0), actuators=("a",))),
        objective=(H2Term("S", "lowpass"), H2Term("T", "flat")),
        h2=(H2Constraint((H2Term("U", "lowpass", channel="b"),), 4.0),) if with_h2 else (),
        poles_at_one=2 if rigid else 0,
    )
    param = Parametrization(order, frd.channel_names, TS)
    return frd, spec, param, spectra


def oracle_for(n_plants=3, *, rigid=False, seed=0):
    """The same plants and spectra on any grid (a model), for refinement and dense verification."""
    def oracle(omega):
        frd = random_plants(n_plants, omega.size, seed=seed, rigid=rigid, omega=omega)
        return frd, {
            "lowpass": Spectrum(omega, 1.0 / np.abs(1 + 1j * omega / (0.1 * np.pi / TS))[None, :], "lowpass"),
            "flat": Spectrum(omega, np.full((1, omega.size), 0.3), "flat"),
        }
    return oracle
