"""The between-points estimate knows the weight between the points: a bound in dB that bends between two
coarse points asks more there than its two samples say (:func:`frdsynth.verify.bounds.weight_rise`), and a
check whose sampled levels stay below 1 but whose weight rises above them between the points is not passed
on the samples alone."""

from __future__ import annotations

import numpy as np

from frdsynth.frd import FRD
from frdsynth.maps import Evaluator
from frdsynth.parametrization import Parametrization
from frdsynth.spec import HinfConstraint, Spec, Weight
from frdsynth.verify import CheckStatus
from frdsynth.verify.bounds import between_points, bound_checks, weight_rise

TWO_PI = 2 * np.pi
# |W| = 1 up to 1.1 rad/s, then falling 20 dB/decade (1.1 / omega), constant beyond 11 rad/s
BENT = Weight.piecewise_db([1.1 / TWO_PI, 11 / TWO_PI], [0.0, -20.0])


def test_rise_of_a_bound_bending_between_two_points_is_its_closed_form():
    # on [1, 2]: the geometric interpolation of |W| falls from 1 to 0.55; at the bend (1.1) it is
    # 0.55^0.1, where |W| is still 1; beyond it log|W| falls faster than the chord (d/dw < 0 up to 1.67)
    r = weight_rise(BENT, np.array([1.0, 2.0, 4.0]))
    assert abs(r[0] - 0.55 ** -0.1) < 1e-12
    assert r[1] == 1.0  # 1.1/omega on [2, 4]: log|W| = log 1.1 - log omega is convex, below its chord: no rise


def test_weights_without_rise():
    om = np.geomspace(1.0, 100.0, 30)
    assert np.all(weight_rise(Weight.constant(3.0), om) == 1.0)
    # a first-order roll-off 1/(s + 1) on a log grid: |W| bends little between neighbouring points
    r = weight_rise(Weight.tf([1.0], [1.0, 1.0]), om)
    assert np.all(r >= 1.0) and r.max() < 1.01
    assert np.all(weight_rise(Weight.points(om, np.ones(om.size)), om) == 1.0)


def test_a_check_below_1_at_the_points_is_not_passed_where_the_weight_rises_between_them():
    # a constant plant and controller: M = S constant, so the phase does not turn and only the weight rises
    omega = np.concatenate([np.array([1.0, 2.0]), np.linspace(3.0, 30.0, 40)])
    Ts = 0.01
    frd = FRD(omega, np.full((1, 1, omega.size), 1.0 + 0j), Ts)
    param = Parametrization(1, frd.channel_names, Ts)
    theta = np.zeros(param.n_theta)  # K = X / Y with X = 0: S = 1
    scale = 0.97  # |W S| = 0.97 at omega = 1, below the bound at every sample
    db = 20 * np.log10(scale)
    c = HinfConstraint("S", Weight.piecewise_db([1.1 / TWO_PI, 11 / TWO_PI], [db, db - 20]), name="bent")
    ev = Evaluator(frd, Spec(hinf=(c,)), param, {})
    (level,) = ev.hinf_values(theta)
    assert abs(level[0, 0] - scale) < 1e-12 and level.max() < 1.0
    bp = between_points(level, ev.map_at(theta, "S", None, None), omega, c.weight)
    assert abs(bp.level - scale * 0.55 ** -0.1) < 1e-9 and bp.index == 0
    (check,) = bound_checks(theta, ev, omega[::7])
    assert check.status is CheckStatus.UNVERIFIED and "the weight's rise between the points" in check.detail
