"""The one pipeline with plant sources other than files: python-control models (a model source with
eigenvalue checks), and the record it writes."""

from __future__ import annotations

import json

import control
import numpy as np
import pytest

import _plants as P
from frdsynth.errors import ValidationError
from frdsynth.frd import Spectrum
from frdsynth.parametrization import Parametrization
from frdsynth.pipeline import PlantSource, design
from frdsynth.record import FORMAT, DesignRecord, load_record, save_design
from frdsynth.spec import H2Term, HinfConstraint, Spec, Weight
from frdsynth.verify import CheckKind, CheckStatus


def _systems(kind=2):
    return [control.ss(*P.discrete_ss(kind, u), P.TS) for u in range(len(P.UNITS))]


def _spec():
    return Spec(hinf=(HinfConstraint("S", Weight.bound(2.0), name="|S| <= 6 dB"),),
                objective=(H2Term("S", "d"),), poles_at_one=2, margin=0.01)


def _spectra(omega):
    return {"d": Spectrum(omega, (1 / np.abs(1 + 1j * omega * 0.005))[None], "d")}


def test_python_control_source_matches_the_model():
    omega = 2 * np.pi * P.grid("log", 500)
    src = PlantSource.from_control(_systems(), omega, channel_names=("motor",))
    assert src.kind == "python-control" and src.is_model
    np.testing.assert_allclose(src.frd.response[1, 0], P.response(2, 1, omega / (2 * np.pi)), rtol=1e-9)
    with pytest.raises(ValidationError, match="discrete-time"):
        PlantSource.from_control([control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]])], omega)


def test_design_from_python_control_models(tmp_path):
    omega = 2 * np.pi * P.grid("log", 600)
    src = PlantSource.from_control(_systems(), omega, channel_names=("motor",))
    param = Parametrization(8, ("motor",), P.TS)
    d = design(src, _spec(), param, spectra=_spectra, iterations=1)
    ver = d.verification
    assert ver.status is CheckStatus.PASSED, ver.summary()
    eig = ver.of_kind(CheckKind.STABILITY_EIGENVALUES)
    assert len(eig) == 1 and eig[0].passed and eig[0].actuators == ("motor",)
    assert eig[0].name == "stability (state-space eigenvalues)"
    assert eig[0].detail.endswith(") of the python-control models")
    # the source's eigenvalue check agrees with the closed loop built independently in _plants
    assert max(eig[0].evidence["pole_radius"]) == pytest.approx(P.closed_loop_radius(2, d.controller), rel=1e-9)
    assert P.closed_loop_radius(2, d.controller) < 1.0 and P.true_peak_db(2, d.controller) < 6.03
    # the H-infinity bound was refined on the model where the grid could not resolve it
    (bound,) = ver.of_kind(CheckKind.HINF)
    assert bound.name == bound.constraint == "|S| <= 6 dB" and bound.actuators is None
    assert bound.evidence["grid"] == "model"
    rec = DesignRecord.of(d).as_dict()
    assert rec["format"] == FORMAT and rec["status"] == "verified" and rec["source"]["data_file"] is None
    assert [p["plant"] for p in rec["plants"]] == list(src.frd.plant_names)
    assert set(rec["plants"][0]["h2_terms"]) == {"S·d"}
    assert [c["kind"] for c in rec["verification"]["checks"]] == ["hinf", "stability-eigenvalues"]
    # the design directory: the verified controller and the record, no data file for a model source
    assert save_design(tmp_path, d) == tmp_path / "controller.json"
    assert load_record(tmp_path) == json.loads(json.dumps(rec, allow_nan=False))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["controller.json", "metrics.json"]


def test_unstable_design_is_caught_by_eigenvalues():
    omega = 2 * np.pi * P.grid("log", 600)
    src = PlantSource.from_control(_systems(), omega, channel_names=("motor",))
    d = design(src, _spec(), Parametrization(8, ("motor",), P.TS), spectra=_spectra, iterations=0)
    from frdsynth.controller import Controller

    K = d.controller
    flipped = Controller.from_polynomials(K.den, -K.num, K.Ts, K.channel_names)
    check = src.state_space_check(flipped)[0]
    assert check.status is CheckStatus.FAILED
    assert max(check.evidence["pole_radius"]) == pytest.approx(P.closed_loop_radius(2, flipped), rel=1e-9)


def test_record_format_is_checked(tmp_path):
    (tmp_path / "metrics.json").write_text(json.dumps({"format": "frdsynth.design/2"}))
    with pytest.raises(ValidationError, match="this frdsynth reads 'frdsynth.design/1'"):
        load_record(tmp_path)
    (tmp_path / "metrics.json").write_text(json.dumps({"cases": []}))
    with pytest.raises(ValidationError, match="not a frdsynth design record"):
        load_record(tmp_path)
