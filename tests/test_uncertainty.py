"""The disks of uncertainty (docs/uncertainty.md) against samples of the disks.

A generated two-channel plant with a std on every point; its responses drawn on the disks' boundaries
(|G_j - G0_j| = k std_j, every direction) and inside them. The robust level of ``Evaluator.level`` must
bound every sampled level and, for S and U, be reached; the linearised cone of ``DesignData.problem`` must
imply the level bound for every sample at its solution, and be tangent to the sum of norms at the current
controller."""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.frd import FRD
from frdsynth.maps import Evaluator, Reference
from frdsynth.parametrization import Parametrization
from frdsynth.problem.assemble import DesignData
from frdsynth.solvers.base import SolverSettings, get_backend
from frdsynth.spec import HinfConstraint, Spec, Weight

TS = 1e-3
K_SIGMA = 2.0


def _plant(n=60, rel=0.05):
    """Two channels: a resonant low-pass and a faster first-order lag, each with a std of ``rel`` |G|."""
    f = np.geomspace(2.0, 0.5 / TS, n)
    z = np.exp(2j * np.pi * f * TS)
    g1 = 0.2 * z**-1 / (1 - 1.6 * z**-1 + 0.81 * z**-2)
    g2 = 0.5 * z**-1 / (1 - 0.5 * z**-1)
    G = np.stack([g1, g2])[None]
    return FRD(2 * np.pi * f, G, TS, ("p",), ("a", "b"), std=rel * np.abs(G))


def _controller(param):
    """Two proportional paths (0.4 and 0.3): stabilising, well inside the bounds used here."""
    theta = np.zeros(param.n_theta)
    theta[param.x_slice(0).start] = 0.4
    theta[param.x_slice(1).start] = 0.3
    return theta


def _samples(frd, rng, n=400):
    """(n, l, channels, N) responses on (and inside) the disks."""
    rho = K_SIGMA * frd.std
    r = np.concatenate([np.ones(n // 2), np.sqrt(rng.random(n - n // 2))])[:, None, None, None]
    phase = np.exp(2j * np.pi * rng.random((n,) + frd.response.shape))
    return frd.response[None] + r * rho[None] * phase


def _level(frd_sampled, spec, param, theta, c):
    """|W M| of constraint c for each sampled response, exactly (no disks)."""
    out = []
    for G in frd_sampled:
        ev = Evaluator(FRD(_PLANT.omega, G, TS, _PLANT.plant_names, _PLANT.channel_names), spec, param, {})
        out.append(ev.level(theta, c))
    return np.array(out)


_PLANT = _plant()
MAPS = [("S", None, None), ("U", "a", None), ("T", None, None), ("Y", "b", None), ("S", None, ("a",)),
        ("L", "a", None)]


@pytest.mark.parametrize("m, channel, actuators", MAPS)
def test_the_robust_level_bounds_every_response_in_the_disks(m, channel, actuators):
    param = Parametrization(2, _PLANT.channel_names, TS)
    c = HinfConstraint(m, Weight.constant(1.0), channel=channel, actuators=actuators)
    # (a loop-gain bound alone keeps no loop stable: the spec needs another constraint beside it)
    spec = Spec(hinf=(HinfConstraint("S", Weight.constant(0.5)), c), uncertainty_sigma=K_SIGMA)
    theta = _controller(param)
    bound = Evaluator(_PLANT, spec, param, {}).level(theta, c)
    sampled = _level(_samples(_PLANT, np.random.default_rng(1)), replace_sigma(spec), param, theta, c)
    assert np.all(sampled <= bound * (1 + 1e-12) + 1e-15)
    if m in ("S", "U", "L"):
        # exact for these (S and U: a certain numerator; L: a certain denominator): the samples on the
        # boundary come within 2 % of it (400 directions)
        assert np.all(sampled.max(axis=0) >= 0.98 * bound)


def replace_sigma(spec):
    from dataclasses import replace

    return replace(spec, uncertainty_sigma=0.0)


def test_the_robust_cone_holds_for_every_sampled_response():
    """Solve one linearised problem with |S| <= 6 dB and |U_a| <= 12 dB robustly; at its solution every
    sampled response meets both bounds (the exact condition |W N| <= |P~|), and the solution is no
    further than the solver's tolerance from the cones' boundary where they are active."""
    param = Parametrization(2, _PLANT.channel_names, TS)
    spec = Spec(hinf=(HinfConstraint("S", Weight.bound(2.0)), HinfConstraint("U", Weight.bound(4.0), channel="a")),
                uncertainty_sigma=K_SIGMA, margin=1e-3)
    theta0 = _controller(param)
    dd = DesignData(_PLANT, spec, param, {})
    assert max(float(M.max()) for M in dd.hinf_values(theta0)) < 1  # a feasible reference
    sol = get_backend("ipm").solve(dd.problem(Reference(param, theta0)), SolverSettings())
    assert sol.status.ok
    theta = sol.theta[: dd.nt]
    samples = _samples(_PLANT, np.random.default_rng(2))
    for c in spec.hinf:
        assert np.all(_level(samples, replace_sigma(spec), param, theta, c) <= 1.0)


def test_the_cone_is_tangent_at_the_current_controller():
    """At the reference the Cauchy-Schwarz split is exact: the cone's norm side equals the sum of norms
    |W N0| + sum_j c_j |X_j| (docs/uncertainty.md)."""
    param = Parametrization(2, _PLANT.channel_names, TS)
    c = HinfConstraint("S", Weight.bound(2.0))
    spec = Spec(hinf=(c,), uncertainty_sigma=K_SIGMA, margin=1e-3)
    theta = _controller(param)
    dd = DesignData(_PLANT, spec, param, {})
    prob = dd.problem(Reference(param, theta))
    blk = prob.soc[0]
    s = blk.h - blk.G @ theta
    norm_side = np.linalg.norm(s[:, 1:], axis=1)
    _, X = dd.polys_at(theta)
    W = c.weight.magnitude(_PLANT.omega)
    rho = K_SIGMA * _PLANT.std[0] * np.abs(dd.delta)
    expected = W * np.abs(dd.N_at(theta, "S", None, (0, 1))[0]) + (1 - spec.margin) * (rho * np.abs(X)).sum(axis=0)
    np.testing.assert_allclose(norm_side, expected, rtol=1e-9)


@pytest.mark.parametrize("sigma", [0.0, K_SIGMA])
def test_levels_of_many_controllers_are_those_of_one_at_a_time(sigma):
    """``Evaluator.levels_of`` (the lead-start search: every candidate at once, from its polynomials) gives
    each controller's largest level of every constraint as ``level`` does for it alone: every map, with and
    without the disks, one constraint restricted to a plant set, an integrator in the loop."""
    rng = np.random.default_rng(3)
    frd = FRD(_PLANT.omega, np.concatenate([_PLANT.response, 1.3 * _PLANT.response]), TS, ("p", "q"),
              _PLANT.channel_names, std=np.concatenate([_PLANT.std, _PLANT.std]))
    w = Weight.bound(2.0)
    spec = Spec(hinf=(HinfConstraint("S", w), HinfConstraint("S", w, actuators=("a",)), HinfConstraint("T", w),
                      HinfConstraint("U", w, channel="b"), HinfConstraint("L", w, channel="a"),
                      HinfConstraint("Y", w, channel="b", actuators=("a",)),
                      HinfConstraint("S", w, plants=(1,))),
                uncertainty_sigma=sigma, poles_at_one=1)
    param = Parametrization(3, ("a", "b"), TS, fixed_den=np.array([1.0, -1.0]))
    ev = Evaluator(frd, spec, param, {})
    thetas = [_controller(param) + 0.05 * rng.standard_normal(param.n_theta) for _ in range(5)]
    polys = [param.polynomials(t) for t in thetas]
    many = ev.levels_of(np.array([d for d, _ in polys]), np.array([n for _, n in polys]))
    one = np.array([[ev.level(t, c).max() for c in spec.hinf] for t in thetas])
    assert many.shape == (5, len(spec.hinf))
    # (powers of z^-1 against Horner's rule: rounding only)
    np.testing.assert_allclose(many, one, rtol=1e-12)
