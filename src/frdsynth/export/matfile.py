"""The controller as a MATLAB ``.mat`` file (v5, readable by MATLAB, Octave and scipy).

For every actuator channel ``<ch>`` (e.g. ``vcm``, ``pzt``) the file holds a struct ``Cd_<ch>`` with
fields

* ``A`` (nx x nx), ``B`` (nx x 1), ``C`` (1 x nx), ``D`` (1 x 1): the path's realisation
  x[k+1] = A x[k] + B e[k], u[k] = C x[k] + D e[k] (an empty ``A`` for a static gain);
* ``Ts``: the sampling time in s;
* ``num``, ``den`` (1 x q+1): the transfer function in powers of z^-1 (``den(1) = 1``), i.e.
  ``tf(num, den, Ts, 'Variable', 'z^-1')``.

plus ``Ts`` (s) and ``channels`` (a cell array of the channel names, in the controller's order).

In the benchmark's MATLAB simulation, replace its controller by::

    load ctrl.mat                       % Cd_vcm, Cd_pzt, Ts, channels
    Cd_vcm = ss(Cd_vcm.A, Cd_vcm.B, Cd_vcm.C, Cd_vcm.D, Cd_vcm.Ts);
    Cd_pzt = ss(Cd_pzt.A, Cd_pzt.B, Cd_pzt.C, Cd_pzt.D, Cd_pzt.Ts);

(the names the benchmark's model uses for the discrete VCM and PZT controllers), before running the
simulation script; ``tf(Cd_vcm)`` or ``tf(S.num, S.den, S.Ts, 'Variable', 'z^-1')`` give the transfer
functions. The sampling time must equal the benchmark's controller sampling time.
"""

from __future__ import annotations

import io
import re

import numpy as np

from ..controller import Controller
from ..errors import ValidationError
from ..io.files import atomic_write_bytes

_MATLAB_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,59}\Z")


def mat_variables(ctrl: Controller) -> dict:
    """The variables written by :func:`write_mat`: ``Cd_<ch>`` structs (as dicts), ``Ts``, ``channels``."""
    out: dict = {}
    for name, p in zip(ctrl.channel_names, ctrl.paths):
        if not _MATLAB_NAME.match(name):
            raise ValidationError(f"channel name {name!r} cannot form a MATLAB variable name 'Cd_{name}'")
        nx = p.order
        out[f"Cd_{name}"] = {
            "A": np.asarray(p.A, dtype=float).reshape(nx, nx),
            "B": np.asarray(p.B, dtype=float).reshape(nx, 1),
            "C": np.asarray(p.C, dtype=float).reshape(1, nx),
            "D": np.asarray(p.D, dtype=float).reshape(1, 1),
            "Ts": float(ctrl.Ts),
            "num": np.asarray(p.num, dtype=float)[None, :],
            "den": np.asarray(p.den, dtype=float)[None, :],
        }
    out["Ts"] = float(ctrl.Ts)
    out["channels"] = np.array(list(ctrl.channel_names), dtype=object)
    return out


def write_mat(ctrl: Controller, path) -> None:
    """Write the controller's ``.mat`` file (layout in the module docstring) atomically."""
    from scipy import io as sio

    buf = io.BytesIO()
    sio.savemat(buf, mat_variables(ctrl), format="5", oned_as="row")
    atomic_write_bytes(path, buf.getvalue())
