"""Generate the raw closed-loop records of ``examples/closed_loop``: ``servo.mat``.

The plant
---------
A positioning axis: a rigid body (a double integrator) with a lightly damped collocated mode at
150 Hz (damping 2 %), above the loop's crossover (about 20 Hz). Continuous model, position per volt::

    G(s) = k * (1/s^2 + r/(s^2 + 2 zeta w1 s + w1^2))

discretised with a zero-order hold at Ts = 1 ms (:func:`plant`; :func:`frequency_response` is its exact
response). It cannot be measured in open loop (the rigid body drifts away), so it is measured in its
loop.

The experiment
--------------
A stabilising lead controller (:func:`controller`: crossover 20 Hz, Tustin at Ts) closes the loop
u = r - K y; the excitation r, a PRBS of period 1023 samples (1.023 s) of +-0.5 V, is added at the plant
input. Sensor noise (white, 0.5 nm RMS) on the measured y is fed back through K, so u and y both carry it:
a ratio Y/U is biased towards -1/K where the fed-back noise is comparable to r (small here; the loop
of ``tests/test_identify_closed_loop.py`` shows a large bias), so G is estimated through r. The excitation runs for two periods before the recording starts; 8 periods are
recorded (8184 samples). ``servo.mat`` holds u, y, r and Ts as a MATLAB user saves them (column vectors,
a scalar, compressed v5), written by :func:`main` with seeded noise.

Run ``python examples/closed_loop/make_records.py`` to rewrite the file next to this script;
``--noise 0.05 --out DIR`` writes the same experiment with 100 times the sensor noise into DIR (README.md:
why the estimate goes through r). ``tests/test_identify_examples.py`` and
``tests/test_example_closed_loop.py`` import this module to compare the identified FRD and the designed
loop with the model.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import io as sio
from scipy import signal

from frdsynth.identify.excitation import prbs

TS = 1e-3  # s
GAIN = 2000.0  # k: um/V/s^2
MODE_HZ, MODE_DAMPING, MODE_SHARE = 150.0, 0.02, 0.6
CROSSOVER_HZ = 20.0
PERIOD = 1023  # samples: a 10-bit PRBS
PERIODS, WARMUP = 8, 2
AMPLITUDE = 0.5  # V
NOISE_RMS = 5e-4  # um
SEED = 7
HERE = Path(__file__).resolve().parent


def plant() -> tuple[np.ndarray, np.ndarray]:
    """G(z) with a zero-order hold at TS: (b, a) in powers of z^-1."""
    w1 = 2 * np.pi * MODE_HZ
    mode = [1.0, 2 * MODE_DAMPING * w1, w1**2]
    num = GAIN * np.polyadd(mode, [MODE_SHARE, 0.0, 0.0])  # 1/s^2 + r/mode over the common denominator
    den = np.polymul([1.0, 0.0, 0.0], mode)
    b, a, _ = signal.cont2discrete((num, den), TS, method="zoh")
    return np.ravel(b), np.ravel(a)


def controller() -> tuple[np.ndarray, np.ndarray]:
    """K(z): a lead (zero at a third of the crossover, pole at three times it) with a roll-off at
    300 Hz, gain for |G K| = 1 at the crossover, Tustin at TS; (c, d) in powers of z^-1."""
    wc = 2 * np.pi * CROSSOVER_HZ
    wz, wp, wf = wc / 3, 3 * wc, 2 * np.pi * 300.0
    num = np.array([1 / wz, 1.0])
    den = np.polymul([1 / wp, 1.0], [1 / wf, 1.0])
    c, d = signal.bilinear(num, den, fs=1 / TS)
    zc = np.exp(1j * wc * TS)
    loop = np.polyval(c, zc) / np.polyval(d, zc) * frequency_response([CROSSOVER_HZ])[0]
    return c / abs(loop), d


def _on_circle(b, a, freq_hz) -> np.ndarray:
    z = np.exp(2j * np.pi * np.asarray(freq_hz) * TS)
    return np.polyval(b, z) / np.polyval(a, z) * z ** (np.size(a) - np.size(b))


def frequency_response(freq_hz) -> np.ndarray:
    """The exact response of the discrete plant at ``freq_hz`` (Hz)."""
    return _on_circle(*plant(), freq_hz)


def controller_response(freq_hz) -> np.ndarray:
    """K at ``freq_hz`` (Hz): -1/K is where the direct estimate Y/U is drawn to."""
    return _on_circle(*controller(), freq_hz)


def closed_loop(r: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """u = r - K y and the measured y = G u + v of the loop, from rest: u = S r - K S v,
    y = G S r + S v with S = 1/(1 + G K) (polynomials in z^-1, exact)."""
    (b, a), (c, d) = plant(), controller()
    ad, bc = np.convolve(a, d), np.convolve(b, c)  # np.polymul would drop b's leading zero (the delay)
    acl = np.zeros(max(ad.size, bc.size))
    acl[:ad.size] += ad
    acl[:bc.size] += bc
    if np.max(np.abs(np.roots(acl))) >= 1:
        raise RuntimeError("the controller does not stabilise the plant")
    u = signal.lfilter(ad, acl, r) - signal.lfilter(np.convolve(a, c), acl, v)
    y = signal.lfilter(np.convolve(b, d), acl, r) + signal.lfilter(ad, acl, v)
    return u, y


def record(rng: np.random.Generator, *, noise_rms: float = NOISE_RMS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The recorded u, y, r (PERIODS periods after WARMUP), (n,) each; ``noise_rms`` (um): the sensor noise."""
    r = np.tile(prbs(PERIOD, amplitude=AMPLITUDE), PERIODS + WARMUP)
    u, y = closed_loop(r, noise_rms * rng.standard_normal(r.size))
    keep = slice(WARMUP * PERIOD, None)
    return u[keep], y[keep], r[keep]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--noise", type=float, default=NOISE_RMS, help="sensor noise RMS in um (default 5e-4)")
    parser.add_argument("--out", type=Path, default=HERE, help="directory of the record (default: beside this script)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    u, y, r = record(np.random.default_rng(SEED), noise_rms=args.noise)
    path = args.out / "servo.mat"
    sio.savemat(path, {"u": u[:, None], "y": y[:, None], "r": r[:, None], "Ts": TS}, do_compression=True)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
