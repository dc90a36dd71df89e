"""A given controller on measured data, plant by plant: margins and closed-loop stability.

Per plant, on the measured grid itself (nothing interpolated): the margins of the loop with every channel
acting (:func:`frdsynth.analysis.loop_margins`: crossover, gain and phase margins with their frequencies,
every crossing, the balanced disk margin, the peak of |S|), and closed-loop stability by the winding
number of P~ with the plant's own pole count at z = 1 read from its data (:func:`.winding.stability_check`),
for every channel acting and, when there are several, for each channel alone (the others failed). A
stability status is passed, failed or unverified, with the evidence. Used by ``frdsynth analyze``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..analysis import Margins, closed_loop, loop_margins
from ..controller import Controller
from ..errors import ValidationError
from ..frd import FRD
from ..parametrization import Parametrization
from ..spec import HinfConstraint, Spec, Weight
from ..parametrization import theta_of
from .checks import Check, CheckStatus
from .poles import estimate_poles_at_one
from .winding import stability_check


@dataclass(frozen=True)
class PlantAnalysis:
    """One plant with the controller: ``margins`` of the loop with every channel acting; ``stability``:
    one winding-number check per actuator subset of ``subsets`` (every channel, then each alone)."""

    plant: str
    margins: Margins
    subsets: tuple[tuple[str, ...], ...]
    stability: tuple[Check, ...]

    @property
    def status(self) -> CheckStatus:
        """Stability of the loop with every channel acting."""
        return self.stability[0].status

    def as_dict(self) -> dict:
        """JSON-ready: ``plant``, the :meth:`Margins.as_dict` keys, ``stability`` (subset label ->
        passed/failed/unverified) and ``margins_are_stability_margins`` (true when the loop with every
        channel acting is stable, false when it is unstable, None when that is unverified)."""
        stable = {CheckStatus.PASSED: True, CheckStatus.FAILED: False}.get(self.status)
        return {
            "plant": self.plant,
            **self.margins.as_dict(),
            "stability": {"+".join(s): c.status.value for s, c in zip(self.subsets, self.stability)},
            "margins_are_stability_margins": stable,
        }


def match_channels(controller: Controller, frd: FRD,
                   mapping: dict[str, str] | None = None) -> tuple[Controller, str | None]:
    """``controller`` with the data's channel names, and a note saying how they were mapped (None when
    the names agree).

    The controller's channels act on the data's channels of the same name; ``mapping`` (controller
    channel -> data channel, ``--map-channels vcm=motor``) renames them first, and then every channel must
    be named. Channels are never matched by order: a controller channel ``vcm`` on data whose channel is
    ``motor`` is a ``ValidationError`` unless mapped, as are another number of channels or another Ts.
    """
    if abs(controller.Ts - frd.Ts) > 1e-9 * frd.Ts:
        raise ValidationError(f"the controller's Ts {controller.Ts:g} s differs from the data's {frd.Ts:g} s")
    ours, theirs = ", ".join(controller.channel_names), ", ".join(frd.channel_names)
    if controller.n_channels != frd.n_channels:
        raise ValidationError(f"the controller has {controller.n_channels} channel(s) ({ours}), the data "
                              f"{frd.n_channels} ({theirs})")
    mapping = dict(mapping or {})
    unknown = [c for c in mapping if c not in controller.channel_names]
    if unknown:
        raise ValidationError(f"--map-channels: the controller has no channel {unknown[0]!r} (it has {ours})")
    names = tuple(mapping.get(c, c) for c in controller.channel_names)
    twice = next((n for n in names if names.count(n) > 1), None)
    if twice is not None:
        raise ValidationError(f"--map-channels: two controller channels would act on the channel {twice!r}")
    if set(names) != set(frd.channel_names):
        missing = [c for c in names if c not in frd.channel_names]
        hint = ",".join(f"{c}={d}" for c, d in zip(controller.channel_names, frd.channel_names))
        raise ValidationError(f"the controller's channel {missing[0]!r} is none of the data's ({theirs}); channels are "
                              f"matched by name: map them with --map-channels (e.g. {hint}) if that is what you mean")
    if not mapping:
        return controller, None
    pairs = ", ".join(f"{c} -> {d}" for c, d in mapping.items())
    return replace(controller, channel_names=names), f"note: controller channels applied to the data's: {pairs}"


def _subsets(channels: tuple[str, ...]) -> tuple[tuple[str, ...], ...]:
    return (channels,) + (tuple((c,) for c in channels) if len(channels) > 1 else ())


def _stability(controller: Controller, frd: FRD, subsets) -> tuple[Check, ...]:
    """The winding-number check of each subset on ``frd`` (one plant) with its own pole count at z = 1.

    The check works on a parametrisation: the controller of any form (state space per path included)
    is put into one of its order with a common denominator; the specification holds only what the
    check reads (a bound that never binds, the pole count)."""
    poles = estimate_poles_at_one(frd)
    param = Parametrization(max(int(controller.order), 1), frd.channel_names, frd.Ts)
    theta = theta_of(controller, param)
    spec = Spec(hinf=(HinfConstraint("S", Weight.bound(1e9)),), poles_at_one=poles.count() or 0)
    out = []
    for subset in subsets:
        check = stability_check(theta, spec, param, frd, tuple(frd.channel_index(c) for c in subset), poles)
        # nothing was declared here: the check's count is the data's own
        declared = f" (declared {spec.poles_at_one})"
        evidence = {k: v for k, v in check.evidence.items() if k != "declared_poles_at_one"}
        out.append(replace(check, name=f"stability {frd.plant_names[0]} [{'+'.join(subset)}] (winding number)",
                           detail=check.detail.replace(declared, ""), evidence=evidence))
    return tuple(out)


def analyze_frd(frd: FRD, controller: Controller) -> list[PlantAnalysis]:
    """Margins and stability of ``controller`` (channels as the data's) with every plant of ``frd``."""
    cl = closed_loop(frd, controller)
    subsets = _subsets(frd.channel_names)
    out = []
    for i, name in enumerate(frd.plant_names):
        margins = loop_margins(cl.L[i], frd.omega)
        out.append(PlantAnalysis(name, margins, subsets, _stability(controller, frd.select(plants=[i]), subsets)))
    return out
