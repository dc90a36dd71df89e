"""The benchmark's example controllers C_dv, C_dp (SPEC section 6) as a frdsynth Controller."""

from __future__ import annotations

from ..controller import Controller
from . import params as P


def example_controller() -> Controller:
    """C_dv (9 states) and C_dp (5 states) from their z-plane zeros, poles and gains; channels (vcm, pzt)."""
    return Controller.from_zpk(
        [(P.CDV_ZEROS, P.CDV_POLES, P.CDV_GAIN), (P.CDP_ZEROS, P.CDP_POLES, P.CDP_GAIN)],
        P.TS,
        ("vcm", "pzt"),
    )
