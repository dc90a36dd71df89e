"""Stability from state-space models: the closed loop of a controller with each plant's model, and the one
check that its largest pole radii make, whatever the source of the models (python-control systems, the
benchmark's cases, a fleet's drives).

A model's eigenvalues decide: the check is passed when every closed-loop pole lies strictly inside the
unit circle and failed otherwise, never unverified.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .checks import Check, CheckKind


def closed_loop_radius(plant, controller_ss) -> float:
    """Largest closed-loop pole radius of a plant (A, B, C, D) with one output and one input per controller
    channel, in the loop u = K e, e = -y, with the controller's (Ak, Bk, Ck, Dk) (channels in the plant's
    input order)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in plant)
    Ak, Bk, Ck, Dk = controller_ss
    # u = Ck xk + Dk e, e = -y, y = C x + D u: u = (I + Dk D)^-1 (Ck xk - Dk C x)
    M = np.linalg.inv(np.eye(Dk.shape[0]) + Dk @ D)
    Au = np.hstack([-M @ Dk @ C, M @ Ck])
    e_row = -(np.hstack([C, np.zeros((1, Ak.shape[0]))]) + D @ Au)
    top = np.hstack([A, np.zeros((A.shape[0], Ak.shape[0]))]) + B @ Au
    bottom = np.hstack([np.zeros((Ak.shape[0], A.shape[0])), Ak]) + Bk @ e_row
    return float(np.max(np.abs(np.linalg.eigvals(np.vstack([top, bottom])))))


def eigenvalue_check(radii: Sequence[float], units: Sequence[str], *, models: str, actuators: tuple[str, ...],
                     label: str = "", what: str = "", evidence: dict | None = None) -> Check:
    """The check of the closed-loop pole radii ``radii`` of the state-space models of ``units`` (one
    radius each, in the same order; ``models``: what they are, e.g. "the python-control models") with the
    channels ``actuators`` acting.

    Its name is ``stability LABEL (state-space eigenvalues, WHAT)`` (``label``: the loop, e.g. "VCM
    only"; ``what``: the models, e.g. "9 cases"; each left out when empty), its detail names the worst
    unit, and its evidence holds every radius (``pole_radius``) and the ``evidence`` given.
    """
    radii = [float(r) for r in radii]
    worst = int(np.argmax(radii))
    head = " ".join(w for w in ("stability", label) if w)
    inside = ", ".join(w for w in ("state-space eigenvalues", what) if w)
    return Check(f"{head} ({inside})", all(r < 1.0 for r in radii),
                 f"largest closed-loop pole radius {radii[worst]:.6f} ({units[worst]}) of {models}",
                 {"evidence": "state-space model", "pole_radius": radii, **(evidence or {})},
                 kind=CheckKind.STABILITY_EIGENVALUES, actuators=tuple(actuators))
