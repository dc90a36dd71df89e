"""The H-infinity objective (``[[objective]]`` with ``norm = "inf"``): against a brute-force search, its
monotone history alone and beside an H2 term, the starts of a spec without constraints, the specification
file, the command line and the record.

The plants: two units of a stable second-order lag with one sample of delay, G = k (1 - p)^2 z^-1 /
(1 - p z^-1)^2 (k, p) = (10, 0.9) and (13, 0.92), sampled at 1 kHz, on 100 log-spaced frequencies from
1 Hz to Nyquist. The weight W1 = (s/2 + 2 pi 10) / (s + 2 pi 1) asks |S| <= 0.1 below 1 Hz and allows
|S| <= 2 at high frequencies. Truth is the closed-loop eigenvalues of these discrete models.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from click.testing import CliRunner
from scipy import signal
from scipy.optimize import minimize

from frdsynth.record import DesignRecord
from frdsynth.cli import main
from frdsynth.errors import ValidationError
from frdsynth.frd import FRD, Spectrum
from frdsynth.io.spec_toml import parse_spec
from frdsynth.maps import Evaluator
from frdsynth.parametrization import Parametrization
from frdsynth.pipeline import PlantSource, design
from frdsynth.spec import H2Term, HinfConstraint, HinfObjective, Spec, Weight
from frdsynth.start import lead_starts
from frdsynth.synthesis import synthesize

TS = 1e-3
UNITS = ((10.0, 0.9), (13.0, 0.92))  # (gain, double pole)
W1_NUM, W1_DEN = [0.5, 2 * np.pi * 10], [1.0, 2 * np.pi * 1]
MARGIN = 1e-3  # the spec's default strictness margin: the design keeps |W1 S| <= 1 - MARGIN
# The design's level may differ from the polished search's optimum by this fraction. The iterations stop when a
# step lowers the objective by less than rel_tol = 1e-5 of it, by then the level has settled to the solvers'
# accuracy: measured, the design's levels 0.601663 (alone) and 0.984406 (constrained) equal the search's to 1e-11;
# 1e-3 leaves room for other solvers' tolerances and BLAS.
LEVEL_TOL = 1e-3


def _freq_hz(n: int = 100) -> np.ndarray:
    return np.geomspace(1.0, 0.5 / TS, n)


def _tf(unit: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit's transfer function in z (descending powers): k (1 - p)^2 z / (z - p)^2."""
    k, p = UNITS[unit]
    return np.array([k * (1 - p) ** 2, 0.0]), np.array([1.0, -2 * p, p * p])


def _frd(freq_hz: np.ndarray) -> FRD:
    z = np.exp(2j * np.pi * freq_hz * TS)
    resp = np.stack([np.polyval(num, z) / np.polyval(den, z) for num, den in map(_tf, range(len(UNITS)))])
    return FRD(2 * np.pi * freq_hz, resp[:, None, :], TS, channel_names=("u",))


def _w1(freq_hz: np.ndarray) -> np.ndarray:
    s = 2j * np.pi * freq_hz
    return np.abs(np.polyval(W1_NUM, s) / np.polyval(W1_DEN, s))


def _eigen_radius(controller) -> float:
    """Largest closed-loop eigenvalue radius over the units, u = K e, e = -y (state-space models)."""
    Ak, Bk, Ck, Dk = controller.ss()
    out = 0.0
    for u in range(len(UNITS)):
        Ag, Bg, Cg, _ = signal.tf2ss(*_tf(u))
        A = np.block([[Ag - Bg @ Dk @ Cg, Bg @ Ck], [-Bk @ Cg, Ak]])
        out = max(out, float(np.max(np.abs(np.linalg.eigvals(A)))))
    return out


# ------------------------------------------------------------------ the brute-force search (order 1)
def _maps(theta: np.ndarray, freq_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """S and U = K S (controllers, units, N) of K = (x0 + x1 z^-1) / (1 + y1 z^-1), theta (controllers, 3) =
    (y1, x0, x1): the design's parametrisation at order 1."""
    theta = np.atleast_2d(theta)
    zi = np.exp(-2j * np.pi * freq_hz * TS)
    y1, x0, x1 = (theta[:, i, None] for i in range(3))
    K = (x0 + x1 * zi) / (1 + y1 * zi)
    S = 1 / (1 + _frd(freq_hz).response[None, :, 0, :] * K[:, None, :])
    return S, K[:, None, :] * S


def _radius(theta: np.ndarray) -> np.ndarray:
    """Largest closed-loop eigenvalue radius over the units (controllers,): the roots of
    (1 + y1 q)(1 - p q)^2 + (x0 + x1 q) k (1 - p)^2 q, q = z^-1, as companion-matrix eigenvalues."""
    theta = np.atleast_2d(theta)
    y1, x0, x1 = theta.T
    out = np.zeros(theta.shape[0])
    for k, p in UNITS:
        b = k * (1 - p) ** 2
        coef = np.stack([y1 - 2 * p + b * x0, p * p - 2 * p * y1 + b * x1, y1 * p * p], axis=1)
        comp = np.zeros((theta.shape[0], 3, 3))
        comp[:, 0, :] = -coef
        comp[:, 1, 0] = comp[:, 2, 1] = 1.0
        out = np.maximum(out, np.abs(np.linalg.eigvals(comp)).max(axis=1))
    return out


def _brute_force(freq_hz: np.ndarray, objective, constraint=None) -> tuple[float, np.ndarray]:
    """The smallest max |objective(S, U)| over stabilising order-1 controllers with max |constraint(S, U)|
    <= 1 - MARGIN: a grid over (y1, x0, x1) in [-1, 1] x [-3, 3]^2 (the controller's pole inside the unit
    circle, the gains well beyond any the constraint allows), then the five best grid points polished by
    SLSQP on the epigraph form (min t s.t. |objective|^2 <= t and |constraint|^2 <= (1 - MARGIN)^2 at every
    point, smooth in theta), each polished controller kept only when it is stabilising."""
    grid = np.stack(np.meshgrid(np.linspace(-1, 1, 21), np.linspace(-3, 3, 41), np.linspace(-3, 3, 41),
                                indexing="ij"), axis=-1).reshape(-1, 3)
    S, U = _maps(grid, freq_hz)
    ok = _radius(grid) < 1
    if constraint is not None:
        ok &= np.abs(constraint(S, U)).max(axis=(1, 2)) <= 1 - MARGIN
    level = np.where(ok, np.abs(objective(S, U)).max(axis=(1, 2)), np.inf)

    def rows(z):
        S_, U_ = _maps(z[:3], freq_hz)
        out = [z[3] - np.abs(objective(S_, U_)).ravel() ** 2]
        if constraint is not None:
            out.append((1 - MARGIN) ** 2 - np.abs(constraint(S_, U_)).ravel() ** 2)
        return np.concatenate(out)

    best = (np.inf, None)
    for i in np.argsort(level)[:5]:
        z0 = np.r_[grid[i], level[i] ** 2]
        r = minimize(lambda z: z[3], z0, method="SLSQP", constraints=[{"type": "ineq", "fun": rows}],
                     options={"maxiter": 500, "ftol": 1e-12})
        S_, U_ = _maps(r.x[:3], freq_hz)
        feasible = constraint is None or np.abs(constraint(S_, U_)).max() <= (1 - MARGIN) * (1 + 1e-9)
        if feasible and _radius(r.x[:3])[0] < 1:
            best = min(best, (float(np.abs(objective(S_, U_)).max()), r.x[:3]), key=lambda b: b[0])
    assert best[1] is not None, "the search found no stabilising controller"
    return best


def _design(spec: Spec, freq_hz: np.ndarray, **kw):
    param = Parametrization(1, ("u",), TS)
    return synthesize(_frd(freq_hz), spec, param, **{"iterations": 40, "rel_tol": 1e-5, **kw})


@pytest.mark.parametrize("case", ["min |W1 S| alone", "min |U| s.t. |W1 S| < 1"])
def test_level_matches_a_brute_force_search(case):
    """Order 1, where a local method is fair: both cases have one basin (checked when the test was written:
    SLSQP from the 30 best and 30 random feasible grid points reaches the same optimum from every start that
    ends stabilising), so the local optimum the design converges to is the global one. The design's level, on
    the same grid, is within LEVEL_TOL of the search's optimum, and its controller is stable by the closed-loop
    eigenvalues."""
    f = _freq_hz()
    w1 = _w1(f)
    W1 = Weight.tf(W1_NUM, W1_DEN)
    if case == "min |W1 S| alone":
        spec = Spec(hinf_objective=(HinfObjective("S", W1),))
        best, _ = _brute_force(f, lambda S, U: w1 * S)
    else:
        spec = Spec(hinf=(HinfConstraint("S", W1),),
                    hinf_objective=(HinfObjective("U", Weight.constant(1.0), channel="u"),))
        best, _ = _brute_force(f, lambda S, U: U, lambda S, U: w1 * S)
    res = _design(spec, f)
    level = res.history[-1].levels[0].level
    assert level <= best * (1 + LEVEL_TOL), (level, best)
    # and the search is a fair reference: it finds what the design finds
    assert level >= best * (1 - LEVEL_TOL), (level, best)
    assert _eigen_radius(res.controller) < 1.0
    S, U = _maps(res.theta, f)
    assert np.abs(U if case != "min |W1 S| alone" else w1 * S).max() == pytest.approx(level, rel=1e-9)
    if spec.hinf:
        # (a step that ends the iteration early may be one solved to 1e-6, the synthesis' intermediate tolerance)
        assert np.abs(w1 * S).max() <= (1 - MARGIN) * (1 + 1e-6)


def _assert_monotone(res):
    """Each step's convex bound is at most the previous true objective (the previous controller is feasible,
    with t its own squared level) and at least its own true objective (b <= |P~/Pc|^2): so the true
    objective never increases."""
    for prev, r in zip(res.history, res.history[1:]):
        assert r.bound <= prev.objective * (1 + 1e-6), (r.index, r.bound, prev.objective)
        assert r.objective <= r.bound * (1 + 1e-6), (r.index, r.objective, r.bound)
        assert r.objective <= prev.objective * (1 + 1e-6)


def test_level_alone_never_increases():
    res = _design(Spec(hinf_objective=(HinfObjective("S", Weight.tf(W1_NUM, W1_DEN)),)), _freq_hz())
    assert len(res.history) >= 3
    _assert_monotone(res)
    levels = [r.levels[0].level for r in res.history]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(levels, levels[1:])), levels
    for r in res.history:  # alone, the objective is the squared level
        assert r.objective == pytest.approx(r.levels[0].level ** 2, rel=1e-12)


@pytest.mark.parametrize("solver", ["ipm", "clarabel"])
def test_weighted_sum_with_an_h2_term_never_increases(solver):
    """||S D||_2^2 (D a low-pass) plus 0.05 ||U||_inf^2 subject to |W1 S| < 1: the sum never increases, and
    each record's objective is the plant-averaged H2 term plus the scaled squared level."""
    f = _freq_hz()
    frd = _frd(f)
    d = Spectrum(frd.omega, 1.0 / np.abs(1 + 1j * frd.omega / (2 * np.pi * 20))[None, :], "d")
    spec = Spec(hinf=(HinfConstraint("S", Weight.tf(W1_NUM, W1_DEN)),), objective=(H2Term("S", "d"),),
                hinf_objective=(HinfObjective("U", Weight.constant(1.0), channel="u", scale=0.05),))
    res = synthesize(frd, spec, Parametrization(2, ("u",), TS), spectra={"d": d}, iterations=6, rel_tol=0.0,
                     solver=solver)
    assert len(res.history) == 7
    _assert_monotone(res)
    ev = Evaluator(frd, spec, Parametrization(2, ("u",), TS), {"d": d})
    for r in res.history:
        h2 = ev.term_values(r.theta, spec.objective[0]).mean()
        assert r.objective == pytest.approx(h2 + 0.05 * r.levels[0].level ** 2, rel=1e-12)
    # both parts of the sum matter here: neither is below a tenth of the other at the end
    last = res.history[-1]
    share = 0.05 * last.levels[0].level ** 2 / last.objective
    assert 0.1 < share < 0.9, share


def test_python_api_through_the_pipeline():
    """``pipeline.design`` with python-control models of the units: verified (state-space eigenvalues; the
    objective has no bound, so no H-infinity check of its own), and the record carries the objective."""
    import control

    f = _freq_hz()
    systems = [control.tf(*_tf(u), TS) for u in range(len(UNITS))]
    source = PlantSource.from_control(systems, 2 * np.pi * f, channel_names=("u",))
    spec = Spec(hinf=(HinfConstraint("S", Weight.tf(W1_NUM, W1_DEN), name="W1 S"),),
                hinf_objective=(HinfObjective("U", Weight.constant(1.0), channel="u"),))
    d = design(source, spec, Parametrization(1, ("u",), TS), iterations=20)
    assert d.verification.passed, d.verification.summary()
    assert [c.name for c in d.verification.checks] == ["W1 S", "stability (state-space eigenvalues)"]
    rec = DesignRecord.of(d).as_dict()
    assert rec["spec"]["hinf_objective"] == [{"name": "min Hinf U_u", "map": "U", "channel": "u", "actuators": None,
                                              "plants": None, "scale": 1.0}]
    assert rec["objective_history"] == [it["objective"] for it in rec["iterations"]]
    # the verification grid is denser than the design grid: the level there is at least the design grid's
    last = rec["iterations"][-1]["levels"][0]
    worst = max(p["hinf_objective"]["min Hinf U_u"]["level"] for p in rec["plants"])
    assert worst >= last["level"] * (1 - 1e-9)
    assert worst <= last["level"] * 1.01


# ------------------------------------------------------------------ the specification file
def test_toml_objective_entries():
    sf = parse_spec({
        "hinf": [{"map": "S", "bound_db": 6}],
        "objective": [
            {"map": "S", "spectrum": "d"},  # norm "2", the default
            {"norm": "2", "map": "T", "spectrum": "d", "scale": 2.0},
            {"norm": "inf", "map": "U", "channel": "u"},  # W = 1
            {"norm": "inf", "map": "U", "channel": "u", "bound_db": 20, "scale": 0.5, "plants": [2],
             "name": "peak U"},
            {"norm": "inf", "map": "S", "weight_db": [[10, 0], [100, -20]], "actuators": ["u"]},
            {"norm": "inf", "map": "Y", "channel": "u", "weight_tf": {"num": [1, 0], "den": [1, 100]}},
        ],
    }, src="s.toml")
    spec = sf.spec
    assert [t.map for t in spec.objective] == ["S", "T"] and spec.objective[1].scale == 2.0
    o = spec.hinf_objective
    assert [c.map for c in o] == ["U", "U", "S", "Y"]
    assert o[0].weight == Weight.constant(1.0) and o[0].scale == 1.0 and o[0].name == "min Hinf U_u"
    assert o[1].weight.magnitude(np.array([1.0]))[0] == pytest.approx(0.1)  # W = 1/bound, 20 dB
    assert (o[1].scale, o[1].plants, o[1].name) == (0.5, (1,), "peak U")  # plants numbered from 1 in the file
    assert o[2].actuators == ("u",) and o[2].weight.kind == "pwl_db"
    assert o[3].weight.kind == "tf"
    only = parse_spec({"objective": [{"norm": "inf", "map": "S"}]}, src="s.toml").spec
    assert only.hinf == () and len(only.hinf_objective) == 1


@pytest.mark.parametrize("entry, message", [
    ({"norm": "1", "map": "S"}, r"'norm' must be \"2\" .* or \"inf\""),
    ({"norm": True, "map": "S"}, "'norm' must be"),
    ({"norm": "inf", "map": "S", "spectrum": "d"}, "unknown key 'spectrum'"),
    ({"map": "S", "spectrum": "d", "bound_db": 6}, r"'bound_db' belongs to an H-infinity objective \(norm = \"inf\"\)"),
    ({"norm": "inf", "map": "U"}, "map 'U' needs a channel"),
    ({"norm": "inf", "map": "Q"}, "unknown closed-loop map 'Q'"),
    ({"norm": "inf"}, "missing key 'map'"),
    ({"norm": "inf", "map": "S", "bound_db": 6, "weight_db": 0}, "give at most one of 'bound_db'"),
    ({"norm": "inf", "map": "S", "scale": 0}, "'scale' must be a positive number"),
    ({"norm": "inf", "map": "S", "plants": [0]}, r"'plants' must be a list of plant numbers \(1-based\)"),
    ({"norm": "inf", "map": "S", "channel": 3}, "'channel' must be a string"),
    ({"norm": "inf", "map": "S", "bound_db": 7000}, "'bound_db': a level of 7000 dB is beyond"),
    ({"norm": "inf", "map": "S", "weight_tf": {"num": [float("nan")], "den": [1]}}, "coefficients must be finite"),
    ({"norm": "inf", "map": "L", "channel": "u"}, "at least one H-infinity constraint or objective on S, T, U or Y"),
])
def test_toml_bad_objective_entries_in_one_line(entry, message):
    with pytest.raises(ValidationError, match=message) as exc:
        parse_spec({"objective": [{"map": "S", "spectrum": "d"}, entry]}, src="bad.toml")
    text = str(exc.value)
    assert "\n" not in text
    assert text.startswith("bad.toml: [[objective]] #2: ") or text.startswith("bad.toml: specification: "), text


def test_toml_rel_tol():
    """``[design] rel_tol``: the stopping rule (an H-infinity objective's level can fall slowly for tens of
    steps before it falls fast, so 0 takes every step)."""
    assert parse_spec({"design": {"rel_tol": 0}, "hinf": [{"map": "S", "bound_db": 6}]}).options["rel_tol"] == 0
    with pytest.raises(ValidationError, match=r"^s.toml: \[design\]: 'rel_tol' must be a non-negative number"):
        parse_spec({"design": {"rel_tol": -1e-3}, "hinf": [{"map": "S", "bound_db": 6}]}, src="s.toml")


def test_toml_objective_without_h_infinity_groups_is_refused():
    with pytest.raises(ValidationError, match="needs at least one H-infinity constraint or objective"):
        parse_spec({"objective": [{"map": "S", "spectrum": "d"}]}, src="s.toml")


# ------------------------------------------------------------------ the command line and the record
CLI_SPEC = """
[design]
order = 1
iterations = 20
rel_tol = 0

[[hinf]]
name = "W1 S"
map = "S"
weight_tf = {{ num = {num}, den = {den} }}

[[objective]]
norm = "inf"
map = "U"
channel = "u"
name = "peak U"
"""


def test_cli_design_writes_the_levels(tmp_path):
    """``frdsynth design`` with measured files (400 points, a quarter designed on): exit 0, verified, every
    step taken (rel_tol = 0), and the record and report carry the objective: spec, per-iteration levels, the
    history (the squared level: no H2 term) and the level per plant on all measured points."""
    f = _freq_hz(400)
    frd = _frd(f)
    files = []
    for i in range(len(UNITS)):
        p = tmp_path / f"u{i + 1}.csv"
        G = frd.response[i, 0]
        p.write_text("freq_hz,u_re,u_im\n" + "".join(f"{float(a)!r},{float(g.real)!r},{float(g.imag)!r}\n"
                                                     for a, g in zip(f, G)))
        files += ["--frd", str(p)]
    spec = tmp_path / "spec_with_inf_objective.toml"
    spec.write_text(CLI_SPEC.format(num=W1_NUM, den=W1_DEN))
    out = tmp_path / "out"
    res = CliRunner().invoke(main, ["design", *files, "--spec", str(spec), "--ts", str(TS), "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "peak U" in res.output
    rec = json.loads((out / "metrics.json").read_text())
    assert rec["status"] == "verified"
    assert rec["spec"]["hinf_objective"][0]["name"] == "peak U"
    # every step taken, or a step the solvers could not take from a controller on its bounds said and stopped
    # at (the controller before it kept: synthesis.h2_steps)
    assert rec["settings"]["rel_tol"] == 0
    assert len(rec["iterations"]) == 21 or (len(rec["iterations"]) >= 3
                                            and "keeping the previous one; stop" in res.output)
    for it, value in zip(rec["iterations"], rec["objective_history"]):
        (lv,) = it["levels"]
        assert set(lv) == {"name", "level", "freq_hz", "plant", "scale"}
        assert lv["plant"] in ("u1", "u2") and 1.0 <= lv["freq_hz"] <= 500.0
        assert value == pytest.approx(lv["level"] ** 2, rel=1e-12)
    hist = rec["objective_history"]
    assert all(b <= a * (1 + 1e-6) for a, b in zip(hist, hist[1:])), hist
    assert all("peak U" in p["hinf_objective"] for p in rec["plants"])
    html = (out / "report.html").read_text()
    assert "H∞ objectives: worst level over the plants" in html
    assert "H∞ objectives: max |W M|" in html  # the iterations table's column


def test_starts_without_constraints():
    """With H-infinity objectives only, every start strategy keeps the objective's loop stable: a given
    initial controller goes through phase 1 (no bound to meet) to the phase-aligned centring, and the lead
    starts on the data meet the (absent) bounds."""
    f = _freq_hz()
    spec = Spec(hinf_objective=(HinfObjective("S", Weight.tf(W1_NUM, W1_DEN)),))
    param = Parametrization(1, ("u",), TS)
    gain = param.controller(np.array([0.0, 0.5, 0.0]))
    res = _design(spec, f, initial=gain)
    assert res.history[0].note == "K_0 by phase 1 from the given initial controller (no rounds)"
    _assert_monotone(res)
    assert _eigen_radius(res.controller) < 1.0
    starts = lead_starts(_frd(f), spec, param, {(0,): 0})
    assert starts and all(s.levels == () for s in starts)
    assert all(_radius(s.theta)[0] < 1 for s in starts)


def test_a_step_that_raises_the_objective_is_not_taken(monkeypatch):
    """The previous controller is feasible for every step, so a step's solution that raises the true objective
    is the solver's inaccuracy (seen at levels near 1e-5): here the fourth step's solution is replaced by K_0
    (a worse controller); the synthesis keeps the third step's controller and stops, the history monotone."""
    import frdsynth.synthesis as synthesis

    real = synthesis.get_backend

    class WorseFourthStep:
        def __init__(self, inner):
            self.inner, self.calls, self.k0 = inner, 0, None

        name = "wrapped"

        def solve(self, problem, settings, start=None):
            sol = self.inner.solve(problem, settings, start=start)
            self.calls += 1
            if self.calls == 2:  # the plain form, then its re-centring: K_0
                self.k0 = sol.theta
            if self.calls == 6:  # the fourth step
                sol = replace(sol, theta=np.concatenate([self.k0, sol.theta[self.k0.size:]]))
            return sol

    monkeypatch.setattr(synthesis, "get_backend", lambda name: WorseFourthStep(real(name)))
    lines = []
    res = _design(Spec(hinf_objective=(HinfObjective("S", Weight.tf(W1_NUM, W1_DEN)),)), _freq_hz(),
                  rel_tol=0.0, progress=lines.append)
    assert [r.kind for r in res.history] == ["initial", "h2", "h2", "h2"]
    assert any("raises the objective" in line and "keeping the previous one" in line for line in lines)
    np.testing.assert_array_equal(res.theta, res.history[-1].theta)
    _assert_monotone(res)
