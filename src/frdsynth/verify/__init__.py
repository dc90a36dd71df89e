"""Independent checks of a designed controller (METHOD section 3).

The design enforces its conditions on the design grid only. Here they are re-checked on a verification
grid (the measured points, or a model's dense grid) with evidence of their own:

* the H-infinity bounds (:mod:`.bounds`): on points the design did not use, on a grid fine enough for the
  maps' resonances; with measured data also below the lowest measured frequency on the extrapolated plant
  (:mod:`.below`), which can fail a bound or leave it unverified, never pass it;
* closed-loop stability, from state-space models through a caller-supplied function (a model; its checks
  made by :func:`.statespace.eigenvalue_check`), or from the winding number of P~ with the plants' pole
  count at z = 1 read from the data (:mod:`.winding`, :mod:`.poles`).

Every check is passed, failed or unverified (:mod:`.checks`); a design is verified only when every check
passed.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Callable

import numpy as np

from ..frd import FRD
from ..parametrization import Parametrization
from ..maps import Evaluator
from ..spec import Spec
from .below import BelowData
from .bounds import bound_checks, independent_points, refine_on_model
from .extrapolation import extrapolate
from .checks import Check, CheckKind, CheckStatus, Verification
from .poles import PoleEstimate, check_declared, estimate_poles_at_one
from .winding import stability_check, winding_numbers

__all__ = ["Check", "CheckKind", "CheckStatus", "Verification", "PoleEstimate", "estimate_poles_at_one",
           "check_declared", "verify_design", "winding_numbers", "independent_points"]


def verify_design(
    theta: np.ndarray,
    spec: Spec,
    param: Parametrization,
    *,
    frd: FRD,
    design_omega: np.ndarray | None,
    state_space_check: Callable[[object], list[Check]] | None = None,
    poles: PoleEstimate | None = None,
    model: bool = False,
    oracle: Callable[[np.ndarray], FRD] | None = None,
) -> Verification:
    """Re-check the H-infinity bounds and the stability of the controller ``param.controller(theta)``.

    Parameters
    ----------
    frd : the plants on the verification grid (all measured points, or a model's dense grid).
    design_omega : (N_d,) rad/s, the design grid the controller was computed on (after refinement); the
        points of ``frd`` not in it are the independent evidence.
    state_space_check : optional; stability checks from state-space models (evidence of its own). Without
        it, stability is the winding number of P~ with the pole count of ``poles``.
    poles : the plants' poles at z = 1; default: estimated from ``frd``, never taken from the spec.
    model : ``frd`` comes from a plant model (reported in the evidence).
    oracle : the plant model, ``oracle(omega) -> FRD`` (implies ``model``): intervals of the grid too coarse
        for a bound are refined on it (:func:`.bounds.refine_on_model`).

    Measured data (no ``model``, ``oracle`` or ``state_space_check``): the bounds are also evaluated below
    the lowest measured frequency on the plant extrapolated there (:mod:`.below`).
    """
    ev = Evaluator(frd, replace(spec, objective=(), h2=()), param, {})
    subsets = ev.hinf_subsets()
    if oracle is not None:
        ev = refine_on_model(theta, ev, oracle)
    measured = not model and oracle is None and state_space_check is None
    if measured:
        poles = poles or estimate_poles_at_one(frd)
    below = BelowData.of(extrapolate(frd, poles), spec, param) if measured else None
    checks = bound_checks(theta, ev, design_omega, model=model or oracle is not None, below=below)
    if state_space_check is not None:
        checks.extend(state_space_check(param.controller(theta)))
    else:
        poles = poles or estimate_poles_at_one(frd)
        for A in subsets:
            checks.append(stability_check(theta, spec, param, frd, A, poles))
    return Verification(tuple(checks))
