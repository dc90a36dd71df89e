"""Records from files (:mod:`frdsynth.identify.records`, :mod:`frdsynth.identify.iddata`): the same record
from CSV, .npz, MAT v5 and v7.3; MATLAB iddata structs (single and multi-experiment, periodic and Inf,
names, time units) read with no options; one experiment per actuator combined into a MISO FRD; every
malformation one line naming the file and the variable, field or option."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import io as sio

import _identify_plants as P
from _matlab_files import Raw, write_mat73
from frdsynth.errors import ValidationError
from frdsynth.identify import IdentifySettings, SignalNames, identify, read_records
from frdsynth.identify.excitation import prbs

N = 127


@pytest.fixture(scope="module")
def signals():
    u = np.tile(prbs(N), 4)
    y = P.simulate(P.plant(), u) + 0.01 * np.random.default_rng(0).standard_normal(u.size)
    return u, y


def _cell(*items) -> np.ndarray:
    """A 1 x n MATLAB cell array for savemat (np.array would stack equal-shaped items into one array)."""
    out = np.empty((1, len(items)), dtype=object)
    for j, item in enumerate(items):
        out[0, j] = item
    return out


def _csv(path, columns: dict):
    names = list(columns)
    rows = np.column_stack([columns[n] for n in names])
    path.write_text("# a record\n" + ",".join(names) + "\n" + "\n".join(",".join(repr(float(v)) for v in r)
                                                                      for r in rows) + "\n")
    return path


def test_every_format_gives_the_same_record(tmp_path, signals):
    u, y = signals
    t = np.arange(u.size) * P.TS
    paths = {"time.csv": _csv(tmp_path / "time.csv", {"t": t, "u": u, "y": y}),
             "plain.csv": _csv(tmp_path / "plain.csv", {"u": u, "y": y})}
    np.savez(tmp_path / "a.npz", u=u, y=y, Ts=P.TS)
    sio.savemat(tmp_path / "v5.mat", {"u": u[:, None], "y": y[:, None], "Ts": P.TS}, do_compression=True)
    write_mat73(tmp_path / "v73.mat", {"u": u, "y": y, "Ts": P.TS})
    files = [paths["time.csv"], tmp_path / "a.npz", tmp_path / "v5.mat", tmp_path / "v73.mat"]
    records = read_records(files) + read_records([paths["plain.csv"]], Ts=P.TS)
    for rec in records:
        assert rec.Ts == pytest.approx(P.TS, rel=1e-9) and rec.input_names == ("u",)
        np.testing.assert_array_equal(rec.input("u"), u)
        np.testing.assert_array_equal(rec.y, y)
    assert [r.name for r in records] == ["time", "a", "v5", "v73", "plain"]


@pytest.mark.parametrize("make, match", [
    (lambda p, u, y: _csv(p / "x.csv", {"u": u, "y": y}),
     r"x\.csv: a CSV file holds no sampling time: give --ts \(s\), or a time column 't' \(s\)"),
    (lambda p, u, y: _csv(p / "x.csv", {"t": np.r_[0, np.cumsum(P.TS * (1 + 0.1 * (np.arange(u.size - 1) == 9)))],
                                        "u": u, "y": y}),
     r"x\.csv, line 13: column 't' is not uniformly spaced in time"),
    (lambda p, u, y: np.savez(p / "x.npz", u=u, Ts=P.TS) or p / "x.npz",
     r"x\.npz: no output 'y' \(the file holds u; --output names the output\)"),
    (lambda p, u, y: np.savez(p / "x.npz", v=u, y=y, Ts=P.TS) or p / "x.npz",
     r"x\.npz: no input 'u' \(the file holds v, y; --input names the input\)"),
    (lambda p, u, y: sio.savemat(p / "x.mat", {"u": u, "y": y}) or p / "x.mat",
     r"x\.mat: holds no sampling time \(a scalar 'Ts' in s\); give --ts"),
    (lambda p, u, y: sio.savemat(p / "x.mat", {"u": u, "y": y[:-1], "Ts": P.TS}) or p / "x.mat",
     r"x\.mat: 'u' has 508 samples and 'y' 507; every signal needs one value per sample"),
])
def test_malformed_records_name_the_file_and_the_signal(tmp_path, signals, make, match):
    path = make(tmp_path, *signals)
    with pytest.raises(ValidationError, match=match):
        read_records([path])


def test_ts_of_the_file_and_of_the_option_must_agree(tmp_path, signals):
    np.savez(tmp_path / "x.npz", u=signals[0], y=signals[1], Ts=P.TS)
    with pytest.raises(ValidationError, match=r"x\.npz: variable 'Ts' is 0.01 s but --ts 0.02 was given"):
        read_records([tmp_path / "x.npz"], Ts=0.02)


def _iddata(y, u, **fields):
    base = {"OutputData": y, "InputData": u, "Ts": P.TS, "Period": np.inf, "InputName": _cell("force"),
            "OutputName": _cell("pos"), "ExperimentName": "Exp1", "Tstart": 0.0, "Notes": np.zeros((0, 0))}
    return base | fields


def test_iddata_with_its_period_and_names_needs_no_options(tmp_path, signals):
    u, y = signals
    sio.savemat(tmp_path / "rig.mat", {"data": _iddata(y[:, None], u[:, None], Period=float(N))})
    (rec,) = read_records([tmp_path / "rig.mat"])
    assert (rec.name, rec.input_names, rec.output_name, rec.period) == ("rig", ("force",), "pos", N)
    res = identify([rec])
    e = res.estimates[0]
    assert (e.method, e.period, e.period_source, e.channel) == ("periodic", N, "the file", "force")
    assert np.mean(P.z_scores(res.frd, P.plant()) <= P.WITHIN) >= P.SHARE


@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_multi_experiment_iddata_gives_a_plant_per_experiment_or_one_merged(tmp_path, version):
    """Three experiments of white-noise input (Period Inf: Welch), names from ExperimentName; --merge
    pools their segments into one plant."""
    rng = np.random.default_rng(1)
    G = P.plant()
    us = [rng.standard_normal(8192) for _ in range(3)]
    ys = [P.simulate(G, u) + 0.05 * rng.standard_normal(u.size) for u in us]
    path = tmp_path / "runs.mat"
    if version == "v5":
        sio.savemat(path, {"d": _iddata(_cell(*(y[:, None] for y in ys)), _cell(*(u[:, None] for u in us)),
                                        ExperimentName=_cell("cold", "warm", "hot"), Period=_cell(*[np.inf] * 3),
                                        Ts=_cell(*[P.TS] * 3))})
    else:
        write_mat73(path, {"d": {"OutputData": [y[:, None] for y in ys], "InputData": [u[:, None] for u in us],
                                 "Ts": P.TS, "Period": np.inf, "InputName": ["force"], "OutputName": ["pos"],
                                 "ExperimentName": ["cold", "warm", "hot"], "Tstart": 0.0, "Notes": ""}})
    records = read_records([path])
    assert [r.name for r in records] == ["cold", "warm", "hot"]
    assert records[1].source == f"{path}, variable 'd', experiment 'warm'"
    assert all(r.period == np.inf for r in records)
    res = identify(records)
    assert res.method == "welch" and res.frd.plant_names == ("cold", "warm", "hot")
    merged = identify(records, IdentifySettings(merge=True))
    assert merged.frd.plant_names == ("runs",) and merged.estimates[0].segments == 3 * res.estimates[0].segments
    assert np.mean(P.z_scores(merged.frd, G) <= P.WITHIN) >= P.SHARE


def test_iddata_time_units_outputs_and_what_is_not_one(tmp_path, signals):
    u, y = signals
    sio.savemat(tmp_path / "ms.mat", {"d": _iddata(y[:, None], u[:, None], Ts=10.0, TimeUnit="milliseconds")})
    assert read_records([tmp_path / "ms.mat"])[0].Ts == pytest.approx(0.01)
    two = np.column_stack([y, 2 * y])
    sio.savemat(tmp_path / "two.mat", {"d": _iddata(two, u[:, None], OutputName=_cell("a", "b"))})
    with pytest.raises(ValidationError, match=r"two\.mat, variable 'd': 2 outputs \(a, b\): choose one with --output"):
        read_records([tmp_path / "two.mat"])
    (rec,) = read_records([tmp_path / "two.mat"], names=SignalNames(output="b"))
    np.testing.assert_array_equal(rec.y, 2 * y)
    sio.savemat(tmp_path / "other.mat", {"s": {"time": np.arange(3.0), "values": np.ones(3)}})
    with pytest.raises(ValidationError) as info:
        read_records([tmp_path / "other.mat"])
    assert str(info.value) == (f"{tmp_path / 'other.mat'}: variable 's' is a struct with the fields time, values, not "
                               "an iddata export (OutputData, InputData, Ts, Period, InputName, OutputName, "
                               "ExperimentName, ...); or save vectors 'u', 'y' and a scalar 'Ts'")
    write_mat73(tmp_path / "object.mat", {"data": Raw("iddata", np.zeros((1, 6), dtype=np.uint32))})
    with pytest.raises(ValidationError, match=r"object\.mat: variable 'data' is of MATLAB class 'iddata', which "
                                              r"frdsynth does not read \(an iddata object: save it as a struct, "
                                              r"s = get\(data\); save file\.mat s"):
        read_records([tmp_path / "object.mat"])
    sio.savemat(tmp_path / "fd.mat", {"d": _iddata(y[:, None], u[:, None], Domain="Frequency")})
    with pytest.raises(ValidationError, match="a Frequency-domain iddata"):
        read_records([tmp_path / "fd.mat"])


def _actuator_files(tmp_path, G_vcm, G_pzt, rng, prefix: str):
    """Two experiments of one unit: each input excited in turn (PRBS), the other recorded at 0."""
    paths = []
    for name, G in (("vcm", G_vcm), ("pzt", G_pzt)):
        u = np.tile(prbs(N), 4)
        quiet = np.zeros_like(u)
        y = P.simulate(G, u) + 0.01 * rng.standard_normal(u.size)
        signals = {"u_vcm": u, "u_pzt": quiet} if name == "vcm" else {"u_vcm": quiet, "u_pzt": u}
        path = tmp_path / f"{prefix}_{name}.npz"
        np.savez(path, y=y, Ts=P.TS, **signals)
        paths.append(path)
    return paths


def test_one_experiment_per_actuator_makes_a_miso_frd(tmp_path):
    rng = np.random.default_rng(2)
    G_vcm, G_pzt = P.plant(), P.plant(f0_hz=20.0, gain=0.3)
    files = _actuator_files(tmp_path, G_vcm, G_pzt, rng, "op1") + _actuator_files(tmp_path, G_vcm, G_pzt, rng, "op2")
    names = SignalNames(inputs=("u_vcm", "u_pzt"))
    res = identify(read_records(files, names=names), IdentifySettings(inputs=names.inputs, channels=("vcm", "pzt")))
    frd = res.frd
    assert frd.plant_names == ("op1", "op2") and frd.channel_names == ("vcm", "pzt")
    assert [(e.plant, e.channel, e.input_name) for e in res.estimates] == [
        ("op1", "vcm", "u_vcm"), ("op1", "pzt", "u_pzt"), ("op2", "vcm", "u_vcm"), ("op2", "pzt", "u_pzt")]
    for j, G in enumerate((G_vcm, G_pzt)):
        z = np.abs(frd.response[:, j] - P.response(G, frd.freq_hz)) / frd.std[:, j]
        assert np.mean(z <= P.WITHIN) >= P.SHARE
    with pytest.raises(ValidationError, match=r"the records do not pair up into plants: 2 excite u_vcm .*; 1 excite "
                                              r"u_pzt .*one experiment per actuator"):
        identify(read_records(files[:3], names=names))
    with pytest.raises(ValidationError, match=r"no record excites the input 'u_pzt' \(each --input is an actuator"):
        identify(read_records(files[:1], names=names), IdentifySettings(inputs=names.inputs))
    both = tmp_path / "both.npz"
    np.savez(both, y=np.ones(600), u_vcm=np.arange(600.0), u_pzt=np.sin(np.arange(600.0)), Ts=P.TS)
    with pytest.raises(ValidationError, match=r"both\.npz: inputs 'u_vcm' and 'u_pzt' both vary .* one experiment "
                                              r"per actuator, the other inputs constant"):
        identify(read_records([both], names=names))
