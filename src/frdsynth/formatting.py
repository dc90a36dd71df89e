"""Frequencies for people: one way to print a frequency in Hz in every message, check detail and report.

On the ground floor (imports nothing of the package, nor NumPy: the command line's ``--help`` loads it): the
verification, the synthesis, the report and the command line all print frequencies, and a lab plant's lie
at 0.01-25 Hz while a disk drive's reach 25 kHz, so a fixed number of decimals reads "at 0 Hz" for 0.098 Hz
on the one and "25213.867 Hz" on the other.
"""

from __future__ import annotations

import math


def hz(f: float, digits: int = 3) -> str:
    """``f`` (Hz) with ``digits`` significant digits and every digit of its integer part, never an exponent:
    0.0978, 0.614, 2.3, 1216, 25200 (``hz(24.951, 4)``: 24.95). "nan" and "inf" as such."""
    f = float(f)
    if not math.isfinite(f):
        return str(f)
    if f == 0:
        return "0"
    decimals = digits - 1 - math.floor(math.log10(abs(f)))
    if decimals <= 0:
        return f"{f:.0f}"
    text = f"{f:.{decimals}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def hz_range(low: float, high: float, digits: int = 3) -> str:
    """``"low-high"`` (:func:`hz`, no unit), or one frequency where both print the same."""
    a, b = hz(low, digits), hz(high, digits)
    return a if a == b else f"{a}-{b}"


def hz_band(low: float, high: float, digits: int = 3) -> str:
    """``"low-high Hz"`` (:func:`hz_range`)."""
    return f"{hz_range(low, high, digits)} Hz"
