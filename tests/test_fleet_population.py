"""Fleet drives: the frdsynth.drive/1 format, the benchmark cases as drives, the seeded population model,
and the hdd modules taking drives where they take cases."""

import json
import pickle

import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.hdd.population import (
    FORMAT,
    Actuator,
    Drive,
    PopulationModel,
    case_drive,
    drive_frd,
    drive_path,
    generate,
    generate_drive,
    load_drive,
    save_drive,
)
from frdsynth.hdd import (
    CASES,
    benchmark_frd,
    design_grid,
    disturbance_spectra,
    example_controller,
    is_stable,
    lifting,
    resolve_cases,
    result_to_json,
    simulate,
)
from frdsynth.hdd import params as P
from frdsynth.hdd.params import TEMPERATURES

# the standard deviation of a standard normal truncated to |z| <= 3 (the model's default)
TRUNC3_STD = 0.98658


def test_json_round_trip_and_exact_keys(tmp_path):
    d = generate(3, 11)[2]
    js = d.to_dict()
    assert set(js) == {"format", "id", "vcm", "pzt", "corner"}
    assert js["format"] == FORMAT and js["id"] == "drive-0002"
    assert set(js["vcm"]) == set(js["pzt"]) == {"gain", "freq_hz", "kappa", "damping"}
    assert [len(js["vcm"][k]) for k in ("freq_hz", "kappa", "damping")] == [16, 16, 16]
    assert [len(js["pzt"][k]) for k in ("freq_hz", "kappa", "damping")] == [8, 8, 8]
    assert js["vcm"]["freq_hz"][0] == 0 and js["vcm"]["damping"][0] == 0
    path = drive_path(tmp_path, 2)
    assert path == tmp_path / "drives" / "drive-0002.json"
    save_drive(d, path)
    back = load_drive(path)
    assert back == d and hash(back) == hash(d)
    assert np.array_equal(back.vcm.freq_hz, d.vcm.freq_hz)  # bit for bit through JSON
    no_corner = Drive(d.id, d.vcm, d.pzt)
    assert set(no_corner.to_dict()) == {"format", "id", "vcm", "pzt"}
    assert Drive.from_dict(json.loads(json.dumps(no_corner.to_dict()))) == no_corner
    assert no_corner != d
    assert pickle.loads(pickle.dumps(d)) == d


def _mutated(path, value):
    js = case_drive(2).to_dict()
    node = js
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return js


@pytest.mark.parametrize("path, value, words", [
    (("format",), "frdsynth.drive/2", "format"),
    (("format",), KeyError, "'format'"),
    (("id",), 7, "id"),
    (("id",), "../etc", "id"),
    (("extra",), 1, "'extra'"),
    (("corner",), "MT", "corner"),
    (("vcm",), [1, 2], "vcm"),
    (("vcm", "gain"), "big", "vcm.gain"),
    (("vcm", "gain"), -1.0, "vcm.gain"),
    (("pzt", "gain"), True, "pzt.gain"),
    (("vcm", "freq_hz"), [0.0] * 15, "vcm.freq_hz"),
    (("pzt", "kappa"), [1.0] * 7 + ["x"], "pzt.kappa"),
    (("pzt", "damping"), KeyError, "'pzt.damping'"),
    (("pzt", "stroke"), 1.0, "'pzt.stroke'"),
    (("vcm", "freq_hz", 0), 10.0, "rigid body"),
    (("vcm", "freq_hz", 3), -6500.0, "vcm.freq_hz[3]"),
    (("pzt", "damping", 1), 0.0, "pzt.damping[1]"),
    (("pzt", "freq_hz", 2), float("nan"), "pzt.freq_hz"),
    (("vcm", "kappa", 0), -1.0, "vcm.kappa[0]"),
])
def test_malformed_drives_raise_one_line_naming_the_field(path, value, words):
    with pytest.raises(ValidationError) as exc:
        Drive.from_dict(_mutated(path, value), src="d.json")
    msg = str(exc.value)
    assert msg.startswith("d.json: ") and words in msg and "\n" not in msg


def test_load_drive_errors_name_the_file(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(ValidationError, match="bad.json: not valid JSON"):
        load_drive(p)
    with pytest.raises(ValidationError, match="no such drive file"):
        load_drive(tmp_path / "missing.json")
    p.write_text("[]")
    with pytest.raises(ValidationError, match="bad.json: a drive must be a JSON object"):
        load_drive(p)
    with pytest.raises(ValidationError, match="not a drive id"):
        drive_path(tmp_path, "a/b")


def test_generate_is_deterministic_and_prefix_closed():
    a = generate(6, 5)
    assert a == generate(6, 5)
    assert generate(3, 5) == a[:3]
    assert generate_drive(4, 5) == a[4]
    assert [d.id for d in a] == [f"drive-000{k}" for k in range(6)]
    assert generate(3, 6) != a[:3]
    assert generate_drive(12345, 0).id == "drive-12345"
    assert generate(0, 1) == []
    for bad in (-1, 2.0, True):
        with pytest.raises(ValidationError, match="n must be"):
            generate(bad, 0)
    with pytest.raises(ValidationError, match="seed"):
        generate(1, -3)


@pytest.fixture(scope="module")
def population():
    return generate(2000, 2024)


def _log_factors(drives, get, nominal, temp_scale):
    """log(value / (nominal x the corner's scaling)), (drives, modes)."""
    return np.array([np.log(get(d) / (nominal * temp_scale(TEMPERATURES[d.corner]))) for d in drives])


def test_spreads_are_as_documented(population):
    m = PopulationModel()
    checks = [
        (m.freq_sigma, lambda d: d.vcm.freq_hz[1:], P.VCM_FREQ_HZ[1:], lambda t: t.vcm_freq),
        (m.damping_sigma, lambda d: d.vcm.damping[1:], P.VCM_ZETA[1:], lambda t: t.vcm_zeta),
        (m.kappa_sigma, lambda d: d.vcm.kappa[1:], P.VCM_KAPPA[1:], lambda t: 1.0),
        (m.freq_sigma, lambda d: d.pzt.freq_hz, P.PZT_FREQ_HZ, lambda t: t.pzt_freq),
        (m.damping_sigma, lambda d: d.pzt.damping, P.PZT_ZETA, lambda t: t.pzt_zeta),
        (m.kappa_sigma, lambda d: d.pzt.kappa, P.PZT_KAPPA, lambda t: 1.0),
        (m.vcm_gain_sigma, lambda d: np.array([d.vcm.gain]), P.VCM_KP, lambda t: 1.0),
        (m.pzt_gain_sigma, lambda d: np.array([d.pzt.gain]), 1.0, lambda t: 1.0),
    ]
    for sigma, get, nominal, scale in checks:
        x = _log_factors(population, get, nominal, scale)
        # 2000 x 15 values: the std is known to about 0.5 %; one value per drive: about 2 %
        tol = 0.03 if x.shape[1] > 1 else 0.07
        assert np.std(x) == pytest.approx(sigma * TRUNC3_STD, rel=tol)
        assert abs(np.mean(x)) < 4 * sigma / np.sqrt(x.size)
        assert np.max(np.abs(x)) <= 3 * sigma * (1 + 1e-12)
    for d in population[:50]:
        assert (d.vcm.freq_hz[0], d.vcm.damping[0], d.vcm.kappa[0]) == (0.0, 0.0, 1.0)
    counts = {t: sum(d.corner == t for d in population) for t in ("LT", "RT", "HT")}
    assert all(abs(c - 2000 / 3) < 80 for c in counts.values()), counts
    g = np.array([d.pzt_gain for d in population])
    assert g.min() < 0.95 and g.max() > 1.05  # covers the benchmark's PZT gains


def test_population_model_options_and_validation():
    rt = generate(20, 1, PopulationModel(corners=("RT",), freq_sigma=0.0))
    assert {d.corner for d in rt} == {"RT"}
    assert all(np.array_equal(d.vcm.freq_hz, P.VCM_FREQ_HZ) for d in rt)
    with pytest.raises(ValidationError, match="corners"):
        PopulationModel(corners=("XT",))
    with pytest.raises(ValidationError, match="freq_sigma"):
        PopulationModel(freq_sigma=-0.1)
    with pytest.raises(ValidationError, match="truncate"):
        PopulationModel(truncate=0)


def test_case_drives_equal_the_benchmark_cases():
    omega = design_grid(150)
    drives = [case_drive(c) for c in CASES]
    ref = benchmark_frd(omega)
    frd = drive_frd(drives, omega)
    assert frd.plant_names == ref.plant_names  # the case drives' ids are case1..case9
    np.testing.assert_allclose(frd.response, ref.response, rtol=1e-12, atol=0)
    assert resolve_cases(drives) == tuple(drives)
    assert resolve_cases([drives[0], 3]) == (drives[0], CASES[2])
    sp, sp_ref = disturbance_spectra(omega, drives), disturbance_spectra(omega)
    np.testing.assert_allclose(sp["d_f"].magnitude, sp_ref["d_f"].magnitude, rtol=1e-12)
    d = drives[3]
    assert (d.number, d.temperature, d.pzt_gain) == (4, "LT", 1.05)


def test_case_drive_simulates_like_its_case():
    K = example_controller()
    ref = simulate(K, cases=[1])
    sim = simulate(K, cases=[case_drive(1)])
    # the drive's frequencies are the case's to the last bit or so (f x 1.04 in Hz, then 2 pi), which
    # 1.1 s of lightly damped dynamics amplify to about 1e-9 in the peak
    assert sim.cases[0].three_sigma_pct == pytest.approx(ref.cases[0].three_sigma_pct, rel=1e-8)
    assert sim.cases[0].max_abs_ycp_nm == pytest.approx(ref.cases[0].max_abs_ycp_nm, rel=1e-7)
    js = result_to_json(sim)["cases"][0]
    assert (js["case"], js["temperature"], js["pzt_gain"]) == ("case1", "LT", 1.0)
    assert result_to_json(ref)["cases"][0]["case"] == 1


def test_drive_caches_stay_bounded_and_a_robust_controller_exists():
    drives = generate(6, 0)
    K = example_controller()
    cases_cached = lifting._case_paths.cache_info().currsize
    # the benchmark's own controller keeps every drive's DSA loop stable: the variation is sane
    assert all(is_stable(K, d) for d in drives)
    # drives go to the bounded cache, never to the cases' unbounded one (a fleet has thousands of drives)
    assert lifting._case_paths.cache_info().currsize == cases_cached
    # and a drive made again from its seed is the same drive: its paths are built once
    assert lifting.lifted_paths(drives[0]) is lifting.lifted_paths(generate_drive(0, 0))


def test_actuator_arrays_are_read_only():
    d = case_drive(5)
    with pytest.raises(ValueError):
        d.vcm.freq_hz[1] = 1.0
    assert isinstance(d.pzt, Actuator)
