"""A regression corpus of the problems the synthesis actually hands its solver: the structured IPM must
reach Clarabel's status and objective (1e-6 relative) on each, from a cold start and warm started.

The problems are built here, small, from real sources: the flexible stage example's four units and six
perturbed ones (the issue's case: the IPM once stopped at its iteration limit there), the generated stages
of every pole count, an ill-scaled copy (the plant in metres instead of micrometres: 1e-6), the benchmark's
paper specification on a coarse grid, and each cone form the synthesis uses: the plain form (K_0), the
phase-aligned H2 step, phase 1's epigraph form, the disks of uncertainty. The large instances (the
benchmark at N = 300 and 10000) are in ``benchmarks/bench_solvers.py``."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

import _plants as P
from frdsynth.frd import FRD
from frdsynth.io.frd_files import read_frd
from frdsynth.io.spec_toml import load_spec, parse_spec
from frdsynth.maps import Reference
from frdsynth.parametrization import Parametrization
from frdsynth.pipeline import subsample
from frdsynth.problem.assemble import DesignData, Epigraph
from frdsynth.solvers.base import SolverSettings, get_backend
from frdsynth.synthesis import synthesize

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "flexible_stage"
SETTINGS = SolverSettings()
REL = 1e-6


def _stage_units(six: bool) -> FRD:
    """The example's four units, or six perturbed ones (frequencies +-5 %, damping +-20 %, gain +-3 %)."""
    sys.path.insert(0, str(EXAMPLE))
    import make_data as M

    if not six:
        return subsample(read_frd(sorted(EXAMPLE.glob("unit*.csv")), Ts=1e-4), 240)
    rng = np.random.default_rng(7)
    units = [replace(u, name=f"u{k + 1}", kf=u.kf * np.exp(0.03 * rng.standard_normal()),
                     f1_hz=u.f1_hz * np.exp(0.05 * rng.standard_normal()),
                     f2_hz=u.f2_hz * np.exp(0.05 * rng.standard_normal()),
                     z1=u.z1 * np.exp(0.2 * rng.standard_normal()), z2=u.z2 * np.exp(0.2 * rng.standard_normal()))
             for k, u in enumerate(M.UNITS[k % 4] for k in range(6))]
    f = M.measurement_grid()[::20]
    G = np.array([M.frequency_response(u, f) for u in units])
    return FRD(2 * np.pi * f, G[:, None, :], M.TS, tuple(u.name for u in units), ("motor",))


def _case(name: str):
    """(frd, spec, param, spectra) of a corpus entry."""
    if name in ("stage4", "stage6"):
        frd = _stage_units(name == "stage6")
        sf = load_spec(EXAMPLE / "spec.toml")
        return frd, sf.spec, Parametrization(10, frd.channel_names, frd.Ts), sf.spectra(frd.omega, frd.n_plants)
    if name.startswith("kind") or name == "ill-scaled":
        kind = 2 if name == "ill-scaled" else int(name[-1])
        f = P.grid("log", 200)
        G = np.array([P.response(kind, u, f) for u in range(2)])
        if name == "ill-scaled":
            G = G * 1e-6  # the position in metres
        frd = FRD(2 * np.pi * f, G[:, None, :], P.TS, ("u1", "u2"), ("motor",))
        import tomllib

        text = P.stage_spec(kind)
        if name == "ill-scaled":
            text = text.replace("bound_db = 6", "bound_db = 6\n[[hinf]]\nmap = \"U\"\nchannel = \"motor\"\n"
                                "bound_db = [[500, 150], [2000, 130]]")
        sf = parse_spec(tomllib.loads(text))
        return frd, sf.spec, Parametrization(6, frd.channel_names, frd.Ts), sf.spectra(frd.omega, frd.n_plants)
    if name == "paper":
        from frdsynth.hdd.disturbances import disturbance_spectra
        from frdsynth.hdd.lifting import CHANNELS, benchmark_frd
        from frdsynth.hdd.presets import get_preset, preset_grid
        from frdsynth.hdd import params as HP

        om = preset_grid(40)
        pre = get_preset("paper")
        return benchmark_frd(om), pre.spec, Parametrization(8, CHANNELS, HP.TS), disturbance_spectra(om)
    raise ValueError(name)


# the flexible stage's problems take Clarabel 5-15 s each, the other pole counts repeat kind 2's forms: they
# run with the slow reproduction runs
CASES = tuple(pytest.param(c, marks=pytest.mark.slow) for c in ("stage4", "stage6", "kind0", "kind1")) + (
    "kind2", "ill-scaled", "paper")


@pytest.fixture(scope="module", params=CASES)
def corpus(request):
    """The case with a reference controller: a design's (K_0 and one H2 step), a point the synthesis
    linearises at."""
    frd, spec, param, spectra = _case(request.param)
    res = synthesize(frd, spec, param, spectra=spectra, iterations=1)
    return request.param, frd, spec, param, spectra, res.theta


def _agree(prob, *, warm=None):
    a = get_backend("clarabel").solve(prob, SETTINGS)
    b = get_backend("ipm").solve(prob, SETTINGS, start=warm)
    assert a.status.ok, a.status
    assert b.status.ok, (b.status, b.iterations, b.info.extra)
    assert abs(b.objective - a.objective) <= REL * max(1.0, abs(a.objective)), (a.objective, b.objective)
    assert b.iterations < SETTINGS.max_iter
    return a, b


def test_plain_form(corpus):
    name, frd, spec, param, spectra, _ = corpus
    dd = DesignData(frd, spec, param, spectra)
    # K_0's problem: a feasibility problem (zero objective) in the plain form; the paper's plain form is
    # infeasible with every group, so its S constraints alone with the others relaxed, as start.py does
    relax = tuple(1.0 if c.map == "S" else 1e6 for c in spec.hinf) if name == "paper" else None
    a = get_backend("clarabel").solve(dd.problem(None, with_objective=False, with_h2_constraints=False,
                                                 hinf_relax=relax), SETTINGS)
    b = get_backend("ipm").solve(dd.problem(None, with_objective=False, with_h2_constraints=False,
                                            hinf_relax=relax), SETTINGS)
    assert a.status == b.status, (a.status, b.status)


@pytest.mark.parametrize("warm", [False, True])
def test_phase_aligned_h2_step(corpus, warm):
    _, frd, spec, param, spectra, theta = corpus
    dd = DesignData(frd, spec, param, spectra)
    _agree(dd.problem(Reference(param, theta)), warm=theta if warm else None)


def test_phase1_epigraph_form(corpus):
    """Every constraint in epigraph form (its squared level minimised, capped at the current one)."""
    _, frd, spec, param, spectra, theta = corpus
    dd = DesignData(frd, spec, param, spectra)
    phase1 = {i: Epigraph(f"t{i}", 1.0 / max(w, 1e-3) ** 2, max(w, 1e-3) ** 2, cap=max(w, 1e-3) ** 2)
              for i, w in enumerate(float(M.max()) for M in dd.hinf_values(theta))}
    _agree(dd.problem(Reference(param, theta), with_objective=False, with_h2_constraints=False, phase1=phase1))


def test_disks_of_uncertainty(corpus):
    """The robust cones (a 1 % std on every point, k = 2) at the same reference, where it still meets them."""
    _, frd, spec, param, spectra, theta = corpus
    frd2 = FRD(frd.omega, frd.response, frd.Ts, frd.plant_names, frd.channel_names, std=0.01 * np.abs(frd.response))
    dd = DesignData(frd2, spec, param, spectra)
    lv = max(float(M.max()) for M in dd.hinf_values(theta))
    relax = tuple(max(1.0, lv / 0.99) for _ in spec.hinf)
    _agree(dd.problem(Reference(param, theta), hinf_relax=relax))
