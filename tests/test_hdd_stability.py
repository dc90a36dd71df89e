"""Closed-loop eigenvalues of the example controllers (DSA and VCM only)."""

import numpy as np
import pytest

from frdsynth.hdd import CASES, TS, closed_loop_poles, example_controller, is_stable
from frdsynth.hdd.lifting import lifted_paths

from _hdd_shared import json_controller


@pytest.mark.parametrize("ctrl_fn", [example_controller, json_controller])
def test_example_dsa_stable_vcm_only_unstable(ctrl_fn):
    ctrl = ctrl_fn()
    for c in CASES:
        assert is_stable(ctrl, c)
        # Measured, not assumed: C_dv alone does not stabilise the VCM (pole radius about 1.11);
        # the benchmark's example relies on the PZT loop.
        radius = np.max(np.abs(closed_loop_poles(ctrl, c, vcm_only=True)))
        assert 1.10 < radius < 1.12
        assert not is_stable(ctrl, c, vcm_only=True)


def test_poles_agree_with_python_control():
    control = pytest.importorskip("control")
    ctrl = example_controller()
    case = CASES[1]
    v, p = lifted_paths(case)
    Kv, Kp = ctrl.to_control()
    L = control.ss(v.As, v.Bs, v.Cs, 0, TS) * Kv + control.ss(p.As, p.Bs, p.Cs, 0, TS) * Kp
    ref = np.max(np.abs(control.feedback(L, 1).poles()))
    assert np.max(np.abs(closed_loop_poles(ctrl, 2))) == pytest.approx(ref, rel=1e-6)
