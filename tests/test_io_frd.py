"""Reading measured FRD from CSV, .npz, MATLAB v5/v7.3, pickles and python-control objects."""

from __future__ import annotations

import pickle

import h5py
import numpy as np
import pytest
from scipy import io as sio

from _matlab_files import write_mat73
from frdsynth.errors import ValidationError
from frdsynth.frd import FRD
from frdsynth.io.frd_files import read_csv, read_frd, read_mat, read_npz, write_csv, write_npz

TS = 1 / 50400.0


@pytest.fixture
def frd() -> FRD:
    rng = np.random.default_rng(7)
    freq_hz = np.geomspace(10.0, 0.5 / TS, 40)
    resp = rng.standard_normal((2, 2, 40)) + 1j * rng.standard_normal((2, 2, 40))
    return FRD(2 * np.pi * freq_hz, resp, TS, ("p1", "p2"), ("vcm", "pzt"))


def assert_same(a: FRD, b: FRD, tol: float = 1e-12) -> None:
    assert a.channel_names == b.channel_names
    assert a.Ts == pytest.approx(b.Ts, rel=1e-15)
    np.testing.assert_allclose(a.omega, b.omega, rtol=tol, atol=0)
    scale = np.max(np.abs(b.response))
    assert np.max(np.abs(a.response - b.response)) <= tol * scale


def write(tmp_path, name: str, text: str):
    path = tmp_path / name
    path.write_text(text)
    return path


def csv_text(rows=((100.0, 1.0, 2.0), (200.0, 3.0, 4.0)), header="freq_hz,vcm_re,vcm_im", comment="# c\n"):
    return comment + header + "\n" + "\n".join(",".join(str(v) for v in r) for r in rows) + "\n"


# ------------------------------------------------------------------------------------------- CSV
@pytest.mark.parametrize("form", ["re_im", "mag_db"])
def test_csv_round_trip(tmp_path, frd, form):
    paths = write_csv(frd, tmp_path, form=form)
    assert [p.name for p in paths] == ["p1.csv", "p2.csv"]
    back = read_frd(paths, Ts=TS)
    assert back.plant_names == ("p1", "p2")
    assert_same(back, frd)


def test_csv_units_comments_and_tabs(tmp_path):
    text = (
        "# measured 2024\n\n"
        "freq_hz\tvcm_mag\tvcm_phase_rad\tpzt_MAG_DB\tpzt_phase_deg\n"
        "# a comment between rows\n"
        "100\t2.0\t0.5\t20\t90\n"
        "200\t0.5\t-1.0\t-6\t-45\n"
    )
    got = read_csv(write(tmp_path, "a.csv", text), Ts=TS)
    assert got.channel_names == ("vcm", "pzt")
    np.testing.assert_allclose(got.freq_hz, [100, 200], rtol=1e-15)
    np.testing.assert_allclose(got.response[0, 0], [2 * np.exp(0.5j), 0.5 * np.exp(-1j)], rtol=1e-14)
    np.testing.assert_allclose(
        got.response[0, 1], [10 * np.exp(0.5j * np.pi), 10 ** (-0.3) * np.exp(-0.25j * np.pi)], rtol=1e-14
    )


def test_csv_channel_selection_and_reorder(tmp_path, frd):
    paths = write_csv(frd, tmp_path)
    got = read_frd(paths, Ts=TS, channels=["pzt"], plant_names=["a", "b"])
    assert got.channel_names == ("pzt",) and got.plant_names == ("a", "b")
    assert_same(got, frd.select(channels=["pzt"]))
    with pytest.raises(ValidationError, match=r"p1\.csv.*no channel 'dms'"):
        read_frd(paths, Ts=TS, channels=["dms"])


@pytest.mark.parametrize(
    "text, pattern",
    [
        (csv_text(rows=((100, 1, 2), (200, "nan", 4))), r"a\.csv, line 4, column 2 'vcm_re': NaN or inf"),
        (csv_text(rows=((100, 1, 2), (200, 3, "inf"))), r"a\.csv, line 4, column 3 'vcm_im': NaN or inf"),
        (csv_text(rows=((100, 1, 2), (200, "x3", 4))), r"a\.csv, line 4, column 2 'vcm_re': not a number \('x3'\)"),
        (csv_text(rows=((100, 1, 2), (150, 1, 2), (150, 3, 4))), r"a\.csv, line 5: frequencies not strictly increasing"),
        (csv_text(rows=((100, 1, 2), (30000, 3, 4))), r"a\.csv, line 4: frequency 30000 Hz is above the Nyquist frequency 25200 Hz"),
        (csv_text(rows=((0, 1, 2), (100, 3, 4))), r"a\.csv, line 3: frequency must be positive"),
        (csv_text(header="freq_hz,vcm_re,pzt_im"), r"a\.csv: column 2 'vcm_re' has no matching column 'vcm_im'"),
        (csv_text(header="freq_hz,vcm_re,vcm_phase_deg"), r"a\.csv: columns 'vcm_re', 'vcm_phase_deg' of channel 'vcm' are not one pair"),
        (csv_text(header="freq_hz,vcm_re,vcm_amp"), r"a\.csv: column 3 'vcm_amp' has no known unit suffix"),
        (csv_text(header="freq_hz,vcm_re,vcm_re"), r"a\.csv: column 3 'vcm_re' repeats column 2"),
        (csv_text(header="f,vcm_re,vcm_im"), r"a\.csv: column 1 must be 'freq_hz'"),
        (csv_text(rows=((100, 1, 2), (200, 3))), r"a\.csv, line 4: 2 values, the header \(line 2\) has 3 columns"),
        (csv_text(rows=((100, 1, 2),)), r"a\.csv: needs at least 2 frequencies"),
        ("# only a comment\n", r"a\.csv: no header line"),
        (csv_text(header="freq_hz,vcm_mag,vcm_phase_deg", rows=((100, 1, 2), (200, -3, 4))),
         r"a\.csv, line 4, column 2 'vcm_mag': linear magnitude must be non-negative"),
    ],
)
def test_csv_errors_name_file_and_line_or_column(tmp_path, text, pattern):
    path = write(tmp_path, "a.csv", text)
    with pytest.raises(ValidationError, match=pattern) as info:
        read_frd(path, Ts=TS)
    assert "\n" not in str(info.value)


def test_csv_inconsistent_grids_name_both_files(tmp_path):
    a = write(tmp_path, "a.csv", csv_text())
    b = write(tmp_path, "b.csv", csv_text(rows=((100, 1, 2), (210, 3, 4))))
    c = write(tmp_path, "c.csv", csv_text(rows=((100, 1, 2), (200, 3, 4), (300, 5, 6))))
    with pytest.raises(ValidationError, match=r"b\.csv: frequency 2 \(210 Hz\) differs from .*a\.csv \(200 Hz\)"):
        read_frd([a, b], Ts=TS)
    with pytest.raises(ValidationError, match=r"c\.csv: 3 frequencies, but .*a\.csv has 2"):
        read_frd([a, c], Ts=TS)


def test_csv_inconsistent_channels_name_both_files(tmp_path):
    a = write(tmp_path, "a.csv", csv_text())
    b = write(tmp_path, "b.csv", csv_text(header="freq_hz,pzt_re,pzt_im"))
    with pytest.raises(ValidationError, match=r"b\.csv: channels \(pzt\) differ from those of .*a\.csv \(vcm\)"):
        read_frd([a, b], Ts=TS)


def test_csv_needs_ts_and_known_suffix(tmp_path):
    a = write(tmp_path, "a.csv", csv_text())
    # the message names the option and why CSV needs it
    with pytest.raises(ValidationError) as info:
        read_frd(a)
    assert str(info.value) == f"{a}: a CSV file holds no sampling time: give it with --ts SECONDS (Ts= in Python)"
    with pytest.raises(ValidationError, match=r"^--ts \(Ts\) must be one positive number of seconds \(got -0\.001\)$"):
        read_frd(a, Ts=-1e-3)
    with pytest.raises(ValidationError, match=r"a\.dat: cannot tell the format"):
        read_frd(tmp_path / "a.dat", Ts=TS)
    with pytest.raises(ValidationError, match=r"missing\.csv: no such file"):
        read_frd(tmp_path / "missing.csv", Ts=TS)
    assert read_frd(a, Ts=TS, fmt="csv").n_plants == 1


# ------------------------------------------------------------------------------------------- npz
def test_npz_round_trip(tmp_path, frd):
    path = tmp_path / "m.npz"
    write_npz(frd, path)
    got = read_frd(path)
    assert got.plant_names == frd.plant_names
    assert_same(got, frd)


def test_npz_omega_without_names_and_ts(tmp_path, frd):
    path = tmp_path / "m.npz"
    np.savez(path, omega=frd.omega, response=frd.response)
    got = read_npz(path, Ts=TS)
    assert got.channel_names == ("u1", "u2") and got.plant_names == ("m_1", "m_2")
    np.testing.assert_allclose(got.omega, frd.omega, rtol=1e-15)
    with pytest.raises(ValidationError, match=r"m\.npz: the file holds no sampling time \(field 'Ts'\): give it with --ts SECONDS"):
        read_npz(path)


@pytest.mark.parametrize(
    "arrays, pattern",
    [
        ({"response": np.ones((1, 1, 3))}, r"m\.npz: missing field 'freq_hz' \(Hz\) or 'omega'"),
        ({"freq_hz": [1.0, 2, 3]}, r"m\.npz: missing field 'response'"),
        ({"freq_hz": [1.0, 2, 3], "response": np.ones((2, 3))}, r"m\.npz: field 'response' must have shape \(plants, channels, 3\)"),
        ({"freq_hz": [1.0, 3, 2], "response": np.ones((1, 1, 3))}, r"m\.npz, field 'freq_hz' index 3: frequencies not strictly increasing"),
        ({"freq_hz": [1.0, 2, 3e5], "response": np.ones((1, 1, 3))}, r"m\.npz, field 'freq_hz' index 3: frequency 300000 Hz is above the Nyquist"),
        ({"freq_hz": [1.0, 2, 3], "response": np.array([[[1, np.nan, 1]]])}, r"m\.npz: field 'response' contains NaN or inf \(plant 1, channel 1, frequency index 2\)"),
        ({"freq_hz": [1.0, 2, 3], "response": np.ones((1, 1, 3)), "Ts": 1e-5}, r"m\.npz: field 'Ts' is 1e-05 s but Ts = 1\.98413e-05 s was given"),
        ({"freq_hz": [1.0, 2, 3], "response": np.ones((1, 2, 3)), "channel_names": ["a"]}, r"m\.npz: field 'channel_names' has 1 names for 2 entries"),
    ],
)
def test_npz_errors_name_file_and_field(tmp_path, arrays, pattern):
    path = tmp_path / "m.npz"
    np.savez(path, **arrays)
    with pytest.raises(ValidationError, match=pattern):
        read_frd(path, Ts=TS)


def test_npz_and_csv_stack(tmp_path, frd):
    csv_paths = write_csv(frd.select(plants=[0]), tmp_path)
    npz = tmp_path / "rest.npz"
    write_npz(frd.select(plants=[1]), npz)
    assert_same(read_frd([*csv_paths, npz], Ts=TS), frd)


# ------------------------------------------------------------------------------------------- MATLAB
def test_mat_v5_round_trip(tmp_path, frd):
    path = tmp_path / "m.mat"
    sio.savemat(path, {"freq_hz": frd.freq_hz, "response": frd.response, "Ts": TS,
                       "channel_names": np.array(["vcm", "pzt"], dtype=object)})
    got = read_frd(path)
    assert_same(got, frd)


def test_mat_v5_one_plant_n_by_channels(tmp_path, frd):
    path = tmp_path / "one.mat"
    sio.savemat(path, {"omega": frd.omega[:, None], "response": frd.response[0].T,
                       "channel_names": np.array(["vcm", "pzt"])})
    got = read_mat(path, Ts=TS)
    assert got.plant_names == ("one",)
    assert_same(got, frd.select(plants=[0]))


def test_mat_v73_round_trip(tmp_path, frd):
    path = tmp_path / "m73.mat"
    write_mat73(path, {"freq_hz": frd.freq_hz, "response": frd.response, "Ts": TS,
                        "channel_names": ["vcm", "pzt"], "plant_names": ["p1", "p2"]})
    assert h5py.is_hdf5(path) and path.read_bytes()[:10] == b"MATLAB 7.3"
    got = read_frd(path)
    assert got.plant_names == ("p1", "p2")
    assert_same(got, frd)


def test_mat_v73_one_plant_and_errors(tmp_path, frd):
    path = tmp_path / "one73.mat"
    write_mat73(path, {"omega": frd.omega, "response": frd.response[1].T})
    assert_same(read_mat(path, Ts=TS), FRD(frd.omega, frd.response[1:2], TS, ("one73",), ("u1", "u2")))
    bad = tmp_path / "bad73.mat"
    write_mat73(bad, {"omega": frd.omega, "response": frd.response[1]})
    with pytest.raises(ValidationError, match=r"bad73\.mat: field 'response' is 2x40; expected plants x channels x 40"):
        read_mat(bad, Ts=TS)
    write_mat73(bad, {"response": frd.response})
    with pytest.raises(ValidationError, match=r"bad73\.mat: missing field 'freq_hz'"):
        read_mat(bad, Ts=TS)


def test_mat_not_a_matfile(tmp_path):
    path = write(tmp_path, "junk.mat", "hello")
    with pytest.raises(ValidationError, match=r"junk\.mat: not a readable MAT-file"):
        read_frd(path, Ts=TS)


# ------------------------------------------------------------------------------------------- objects
def test_python_objects(tmp_path, frd):
    assert read_frd(frd) is frd
    with pytest.raises(ValidationError, match="Ts is"):
        read_frd(frd, Ts=2 * TS)
    import control

    systems = [control.frd(frd.response[i][None], frd.omega, dt=TS, inputs=["vcm", "pzt"]) for i in range(2)]
    assert_same(read_frd(systems, channels=["vcm", "pzt"]), frd)
    assert read_frd(frd.to_control()).channel_names == ("u1", "u2")
    assert_same(read_frd(systems[0], Ts=TS), frd.select(plants=[0]))
    path = tmp_path / "sys.pkl"
    path.write_bytes(pickle.dumps(systems))
    assert_same(read_frd(path, allow_pickle=True), frd)
    path.write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ValidationError, match=r"sys\.pkl: item 1 is a int, not a python-control"):
        read_frd(path, allow_pickle=True)


class _RunsCode:
    """A pickle of this calls ``pathlib.Path.touch`` on its marker when it is loaded: what any pickle may do."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        from pathlib import Path

        return (Path.touch, (Path(self.marker),))


def test_pickle_is_read_only_when_allowed(tmp_path, frd):
    marker = tmp_path / "ran"
    evil = tmp_path / "units.pkl"
    evil.write_bytes(pickle.dumps(_RunsCode(marker)))
    for source, kw in ((evil, {}), (evil, {"fmt": "pickle"}), ([evil], {"Ts": TS})):
        with pytest.raises(ValidationError) as info:
            read_frd(source, **kw)
        assert str(info.value) == (f"{evil}: reading a pickle runs code from the file: pass --allow-pickle if you "
                                   "trust it")
    assert not marker.exists()  # refused before it was unpickled
    renamed = tmp_path / "units.data"
    renamed.write_bytes(evil.read_bytes())
    with pytest.raises(ValidationError, match="runs code from the file"):
        read_frd(renamed, fmt="pickle")
    assert not marker.exists()
    # allowed: it is unpickled (and its code ran), then refused as no FRD
    with pytest.raises(ValidationError, match=r"units\.pkl: item 1 is a NoneType, not a python-control"):
        read_frd(evil, allow_pickle=True)
    assert marker.exists()


# ------------------------------------------------------------------------------------------- not what the suffix says
def test_text_or_binary_named_mat(tmp_path):
    # 20 to 127 bytes without a zero byte up front made scipy index past the end (an IndexError)
    short = write(tmp_path, "short.mat", "freq_hz,g_re,g_im\n100,1,2\n200,3,4\n")
    with pytest.raises(ValidationError) as info:
        read_frd(short, Ts=TS)
    assert str(info.value) == (f"{short}: not a readable MAT-file: no MATLAB header, and it looks like a text "
                               "file (a CSV file needs the suffix .csv)")
    long = write(tmp_path, "long.mat", csv_text(rows=[(100 * k, 1, 2) for k in range(1, 60)]))
    with pytest.raises(ValidationError, match=r"long\.mat: not a readable MAT-file: no MATLAB header, and it looks"):
        read_frd(long, Ts=TS)
    binary = tmp_path / "bin.mat"
    binary.write_bytes(bytes(range(200, 256)) * 3)
    with pytest.raises(ValidationError, match=r"bin\.mat: not a readable MAT-file: no MATLAB header \(v5 files"):
        read_frd(binary, Ts=TS)
    tiny = tmp_path / "tiny.mat"
    tiny.write_bytes(b"\x01\x02")
    with pytest.raises(ValidationError, match=r"tiny\.mat: not a readable MAT-file: 2 bytes, too short"):
        read_frd(tiny, Ts=TS)
    # a v7.3 header on a file that is no HDF5 (scipy: NotImplementedError)
    fake73 = tmp_path / "fake73.mat"
    fake73.write_bytes(b"MATLAB 7.3 MAT-file".ljust(116, b" ") + b"\0" * 8 + b"\x00\x02IM" + b"\0" * 64)
    with pytest.raises(ValidationError, match=r"fake73\.mat: not a readable MAT-file \("):
        read_frd(fake73, Ts=TS)


def test_not_an_npz_archive(tmp_path):
    for name, data in [("text.npz", b"freq_hz,g_re\n1,2\n"), ("noise.npz", bytes(range(256)) * 4)]:
        path = tmp_path / name
        path.write_bytes(data)
        with pytest.raises(ValidationError) as info:
            read_frd(path, Ts=TS)
        # (was: "holds object arrays; store names as string arrays")
        assert str(info.value) == f"{path}: not a NumPy .npz archive (numpy.savez writes a zip file; this is not one)"
    npy = tmp_path / "array.npz"
    with open(npy, "wb") as fh:
        np.save(fh, np.ones(3))
    with pytest.raises(ValidationError, match=r"array\.npz: not a NumPy \.npz archive"):
        read_frd(npy, Ts=TS)


def test_binary_named_csv(tmp_path):
    latin = tmp_path / "latin.csv"
    latin.write_bytes(b"freq_hz,g_re,g_im\n\xb5\xff\n")
    with pytest.raises(ValidationError, match=r"latin\.csv: not a UTF-8 text file \(byte 18; a binary file\?\)"):
        read_frd(latin, Ts=TS)
    nul = tmp_path / "zeros.csv"
    nul.write_bytes(b"freq_hz" + bytes(100))
    with pytest.raises(ValidationError) as info:
        read_frd(nul, Ts=TS)
    assert str(info.value) == f"{nul}: not a text file (a NUL byte at character 8; a binary file?)"


@pytest.mark.parametrize("name, what", [("d.csv", "CSV file"), ("d.npz", "NumPy .npz archive"),
                                        ("d.mat", "MAT-file"), ("d.pkl", "pickle")])
def test_directory_given_as_file(tmp_path, name, what):
    (tmp_path / name).mkdir()
    with pytest.raises(ValidationError) as info:
        read_frd(tmp_path / name, Ts=TS)
    assert str(info.value) == f"{tmp_path / name}: is a directory, not a {what}"


def test_same_file_twice(tmp_path, monkeypatch):
    paths = write_csv(FRD(2 * np.pi * np.array([100.0, 200.0]), np.ones((1, 1, 2)), TS, ("a",), ("vcm",)), tmp_path)
    with pytest.raises(ValidationError) as info:
        read_frd([paths[0], paths[0]], Ts=TS)
    assert str(info.value) == f"{paths[0]}: the same file is given twice; each plant's data once"
    monkeypatch.chdir(tmp_path)
    (tmp_path / "link.csv").symlink_to(paths[0])
    for other in ("./a.csv", "link.csv"):
        with pytest.raises(ValidationError) as info:
            read_frd([paths[0], other], Ts=TS)
        assert str(info.value) == (f"{other}: the same file is given twice (as {paths[0]} and {other}); "
                                   "each plant's data once")


def test_semicolon_csv(tmp_path):
    path = write(tmp_path, "eu.csv", "# exported\nfreq_hz;g_re;g_im\n100;1,5;2\n200;3;4\n")
    with pytest.raises(ValidationError) as info:
        read_frd(path, Ts=TS)
    assert str(info.value) == (f"{path}, line 2: fields are separated by commas (or tabs); this file seems to "
                               "use ';' (a European-locale export?)")


def test_pickle_keeps_the_names_people_gave(tmp_path, frd):
    import control

    named = [control.frd(frd.response[i][None], frd.omega, dt=TS, inputs=["vcm", "pzt"], name=f"unit {i + 1}")
             for i in range(2)]
    path = tmp_path / "named.pkl"
    path.write_bytes(pickle.dumps(named))
    got = read_frd(path, allow_pickle=True)
    assert got.plant_names == ("unit 1", "unit 2") and got.channel_names == ("vcm", "pzt")
    assert_same(got, frd)
    # python-control's defaults (sys[k], u[0]) are nobody's names: ours instead
    path.write_bytes(pickle.dumps(frd.to_control()))
    got = read_frd(path, allow_pickle=True)
    assert got.plant_names == ("plant1", "plant2") and got.channel_names == ("u1", "u2")
    # a named input beside a default one, a named system beside a default one
    mixed = [control.frd(frd.response[i][None], frd.omega, dt=TS, inputs=["vcm", "u[1]"],
                         **({"name": "bench"} if i == 0 else {})) for i in range(2)]
    got = read_frd(mixed)
    assert got.channel_names == ("vcm", "u2") and got.plant_names == ("bench", "plant2")
    clash = [control.frd(frd.response[i][None], frd.omega, dt=TS, inputs=["vcm", "pzt"], name="same")
             for i in range(2)]
    assert read_frd(clash).plant_names == ("plant1", "plant2")
    other = [named[0], control.frd(frd.response[1][None], frd.omega, dt=TS, inputs=["vcm", "dms"])]
    with pytest.raises(ValidationError, match=r"item 2's input labels \(vcm, dms\) differ from item 1's \(vcm, pzt\)"):
        read_frd(other)


# ---------------------------------------------------------------- std (uncertainty per point)
def _frd_with_std():
    omega = 2 * np.pi * np.array([1.0, 2.0, 5.0, 10.0])
    resp = np.array([[[1 + 1j, 0.5, 0.2j, -0.1], [2.0, 1j, -1.0, 0.5 - 0.5j]]])
    std = np.abs(resp) * np.array([0.01, 0.02, 0.05, 0.1])
    return FRD(omega, resp, 1e-3, ("p",), ("a", "b"), std=std)


def test_std_round_trips_through_npz_csv_and_mat(tmp_path):
    from scipy import io as sio

    from frdsynth.io.frd_files import write_csv, write_npz

    f = _frd_with_std()
    write_npz(f, tmp_path / "x.npz")
    g = read_frd(tmp_path / "x.npz")
    np.testing.assert_array_equal(g.std, f.std)
    (path,) = write_csv(f, tmp_path)
    assert "a_std" in path.read_text().splitlines()[1]
    h = read_frd(path, Ts=1e-3)
    np.testing.assert_array_equal(h.std, f.std)
    np.testing.assert_array_equal(h.response, f.response)
    sio.savemat(tmp_path / "m.mat", {"freq_hz": f.freq_hz, "response": f.response, "std": f.std, "Ts": 1e-3})
    np.testing.assert_array_equal(read_frd(tmp_path / "m.mat").std, f.std)
    # select and stacking keep it; plants without std beside plants with one are refused
    assert read_frd([tmp_path / "x.npz", path], Ts=1e-3, channels=["b"]).std.shape == (2, 1, 4)
    FRD(f.omega, f.response, f.Ts, ("q",), f.channel_names)
    write_npz(FRD(f.omega, f.response, f.Ts, ("q",), f.channel_names), tmp_path / "nostd.npz")
    with pytest.raises(ValidationError, match="carries a std"):
        read_frd([tmp_path / "x.npz", tmp_path / "nostd.npz"])


@pytest.mark.parametrize("header, row, match", [
    ("freq_hz,a_re,a_im,a_std,b_re,b_im", "1,1,0,0.1,1,0", "has a '_std' column but 'b' has none"),
    ("freq_hz,a_re,a_im,a_std", "1,1,0,-0.1", "must be non-negative"),
    ("freq_hz,a_std", "1,0.1", "std without the channel's response"),
])
def test_bad_std_columns_are_refused(tmp_path, header, row, match):
    p = tmp_path / "u.csv"
    p.write_text(f"{header}\n{row}\n2{row[1:]}\n")
    with pytest.raises(ValidationError, match=match):
        read_frd(p, Ts=1e-3)


def test_std_must_match_the_response():
    f = _frd_with_std()
    with pytest.raises(ValidationError, match="shape"):
        FRD(f.omega, f.response, f.Ts, std=f.std[:, :1])
    with pytest.raises(ValidationError, match="non-negative"):
        FRD(f.omega, f.response, f.Ts, std=-f.std)
