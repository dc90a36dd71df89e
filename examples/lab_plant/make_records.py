"""Generate the raw lab records of ``examples/lab_plant``: ``op1.mat``, ``op2.mat``, ``op3.mat``.

The plant
---------
A stable low-pass lab plant measured at three operating points (the look-alike of the real case of
``/work/shared/method/REAL-DATA.md`` section 4): DC gain about 1, a first-order corner near the lowest
measured frequency (time constant 1.5-1.7 s: corner about 0.1 Hz), a lightly damped mode near 2 Hz
that moves with the operating point (1.8, 2.0, 2.3 Hz; damping 5-7 %), and an actuator pole at 20 Hz.
Continuous model per operating point, output per volt::

    G(s) = g * [(1 - c)/(tau s + 1) + c wn^2/(s^2 + 2 zeta wn s + wn^2)] / (s/wa + 1)

discretised with a zero-order hold at Ts = 20 ms (:func:`discrete`; :func:`frequency_response` is its
exact response, what ``frdsynth identify`` should find).

The experiment
--------------
A PRBS of period 511 samples (10.22 s; it excites every bin k/(511 Ts), 0.098 ... 24.95 Hz, with equal
power) of +-0.5 V. As in the lab, the excitation runs for one period before the recording starts, then
5 periods are recorded (2555 samples); the default ``--drop-periods 1`` of ``frdsynth identify`` drops
one more, so the estimate averages 4. White sensor noise of 0.9 mV RMS on the output makes the
period-to-period spread of the per-period estimates grow from below 1 % of |G| at low frequency to
20-160 % above 10 Hz. Each record is saved as a MATLAB user saves one (``save op1.mat u y Ts``: column
vectors, a scalar, compressed v5), by :func:`main`; the noise is seeded, so the files are reproducible.

Run ``python examples/lab_plant/make_records.py`` to rewrite the files next to this script;
``--period 2047 --out DIR`` writes the same experiment with a longer PRBS into DIR (README.md: what a
finer frequency resolution buys). ``tests/test_identify_examples.py`` and ``tests/test_example_lab.py``
import this module to compare the identified FRD and the designed loop with the models.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import io as sio
from scipy import signal

from frdsynth.identify.excitation import prbs

TS = 0.02  # s
PERIOD = 511  # samples: a 9-bit PRBS
PERIODS = 5  # recorded, after one period of warm-up
AMPLITUDE = 0.5  # V
NOISE_RMS = 0.9e-3  # sensor noise on the output
ACTUATOR_HZ = 20.0
SEED = 2024
HERE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class OperatingPoint:
    name: str
    gain: float
    tau_s: float  # first-order time constant
    mode_hz: float
    damping: float
    mode_share: float  # c: the mode's part of the DC gain


POINTS = (
    OperatingPoint("op1", 0.98, 1.6, 1.8, 0.06, 0.06),
    OperatingPoint("op2", 1.00, 1.5, 2.0, 0.05, 0.06),
    OperatingPoint("op3", 1.03, 1.7, 2.3, 0.07, 0.06),
)


def continuous(op: OperatingPoint) -> tuple[np.ndarray, np.ndarray]:
    """Numerator and denominator of G(s) (descending powers of s)."""
    wn, wa, c = 2 * np.pi * op.mode_hz, 2 * np.pi * ACTUATOR_HZ, op.mode_share
    mode = [1.0, 2 * op.damping * wn, wn**2]
    num = np.polyadd(np.polymul([1 - c], mode), np.polymul([c * wn**2], [op.tau_s, 1.0]))
    den = np.polymul(np.polymul([op.tau_s, 1.0], mode), [1 / wa, 1.0])
    return op.gain * num, den


def discrete(op: OperatingPoint) -> tuple[np.ndarray, np.ndarray]:
    """G(z) with a zero-order hold at TS: (b, a) in powers of z^-1 for ``scipy.signal.lfilter``."""
    b, a, _ = signal.cont2discrete(continuous(op), TS, method="zoh")
    return np.ravel(b), np.ravel(a)


def frequency_response(op: OperatingPoint, freq_hz) -> np.ndarray:
    """The exact response of the discrete model at ``freq_hz`` (Hz)."""
    b, a = discrete(op)
    z = np.exp(2j * np.pi * np.asarray(freq_hz) * TS)
    return np.polyval(b, z) / np.polyval(a, z) * z ** (a.size - b.size)


def record(op: OperatingPoint, rng: np.random.Generator, *, period: int = PERIOD) -> tuple[np.ndarray, np.ndarray]:
    """The recorded input and output (PERIODS periods of ``period`` samples after one of warm-up), (n,) each."""
    u = np.tile(prbs(period, amplitude=AMPLITUDE), PERIODS + 1)
    y = signal.lfilter(*discrete(op), u) + NOISE_RMS * rng.standard_normal(u.size)
    return u[period:], y[period:]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    parser.add_argument("--period", type=int, default=PERIOD, help="PRBS period in samples, 2^n - 1 (default 511)")
    parser.add_argument("--out", type=Path, default=HERE, help="directory of the records (default: beside this script)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(SEED)
    for op in POINTS:
        u, y = record(op, rng, period=args.period)
        path = args.out / f"{op.name}.mat"
        sio.savemat(path, {"u": u[:, None], "y": y[:, None], "Ts": TS}, do_compression=True)
        print(f"wrote {path}")


if __name__ == "__main__":
    main()
