"""Second-order sections of each actuator path, in scipy's convention.

Each path K_j(z) is a product of sections, one row ``[b0, b1, b2, a0, a1, a2]`` each:

    H_s(z) = (b0 + b1 z^-1 + b2 z^-2) / (a0 + a1 z^-1 + a2 z^-2),   a0 = 1,

exactly what ``scipy.signal.sosfilt`` and MATLAB's ``sos2tf``/``dsp.SOSFilter`` take. Poles and zeros
are paired by ``scipy.signal.zpk2sos(..., pairing="nearest")``; the overall gain is folded into the
first section; a path of odd order has a first-order last pair (``b2 = a2 = 0``); a pure delay appears
as leading zero numerator coefficients (``b0 = 0``). A static gain k is the one section
``[k, 0, 0, 1, 0, 0]``.

The JSON file ``frdsynth.sos/1``::

    {"format": "frdsynth.sos/1", "Ts": 2e-05, "channels": ["vcm", "pzt"],
     "convention": "...", "paths": {"vcm": [[b0, b1, b2, a0, a1, a2], ...], "pzt": [...]}}
"""

from __future__ import annotations

import json

import numpy as np
from scipy import signal

from ..controller import Controller, ControllerPath

FORMAT = "frdsynth.sos/1"
_DELAY_RTOL = 1e-12
CONVENTION = (
    "rows [b0, b1, b2, a0, a1, a2]: H(z) = (b0 + b1 z^-1 + b2 z^-2)/(a0 + a1 z^-1 + a2 z^-2), a0 = 1; "
    "each path is the product of its sections in order; the overall gain is in the first section"
)


def path_sos(path: ControllerPath) -> np.ndarray:
    """Second-order sections of one path, shape (sections, 6), ``[b0 b1 b2 a0 a1 a2]`` rows.

    The z-plane zeros and poles are the roots of the path's ``num`` and ``den`` (powers of z^-1);
    leading ``num`` coefficients below 1e-12 of its largest are taken as zero (a delay).
    """
    num = np.asarray(path.num, dtype=float)
    den = np.asarray(path.den, dtype=float)
    q = max(num.size, den.size)
    num, den = np.pad(num, (0, q - num.size)), np.pad(den, (0, q - den.size))
    if not np.any(num):
        return np.array([[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
    # Leading coefficients at rounding level (a realisation's ss2tf leaves ~1e-15) are a delay, not
    # zeros near infinity.
    delay = int(np.argmax(np.abs(num) > _DELAY_RTOL * np.max(np.abs(num))))
    num[:delay] = 0.0
    zeros = np.roots(num)  # np.roots drops the leading zeros (the delay) and keeps roots at z = 0
    poles = np.roots(den / den[0])
    gain = num[delay] / den[0]
    if poles.size == 0:
        return np.array([[gain, 0.0, 0.0, 1.0, 0.0, 0.0]])
    sos = signal.zpk2sos(zeros, poles, gain, pairing="nearest")
    # zpk2sos fills missing zeros with zeros at z = 0, i.e. it advances the path by `delay` samples;
    # each such zero sits in a section with b2 == 0, which a shift of its numerator turns into z^-1.
    for _ in range(delay):
        k = next(s for s in range(sos.shape[0]) if sos[s, 2] == 0 and np.any(sos[s, :3]))
        sos[k, :3] = [0.0, sos[k, 0], sos[k, 1]]
    return sos


def controller_sos(ctrl: Controller) -> dict[str, np.ndarray]:
    """Second-order sections per path, keyed by channel name in the controller's order."""
    return {name: path_sos(p) for name, p in zip(ctrl.channel_names, ctrl.paths)}


def sos_json(ctrl: Controller) -> str:
    """The ``frdsynth.sos/1`` JSON text of ``ctrl`` (coefficients round-trip exactly)."""
    head = {"format": FORMAT, "Ts": ctrl.Ts, "channels": list(ctrl.channel_names), "convention": CONVENTION}
    lines = ["{"] + [f"  {json.dumps(k)}: {json.dumps(v)}," for k, v in head.items()] + ['  "paths": {']
    paths = controller_sos(ctrl)
    for n, (name, sos) in enumerate(paths.items()):
        rows = ",\n".join(f"      {json.dumps(row)}" for row in sos.tolist())  # one section per line
        lines.append(f"    {json.dumps(name)}: [\n{rows}\n    ]" + ("," if n + 1 < len(paths) else ""))
    return "\n".join(lines + ["  }", "}"]) + "\n"
