import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.hdd import RRO_VARIANCE_NM2, builtin_rro, design_grid, disturbance_spectra, load_rro
from frdsynth.hdd import params as P
from frdsynth.hdd.disturbances import noise

from _hdd_shared import shared_file


# MATLAB `rng(1, 'twister'); rand(5, 1)` as MATLAB displays it (format short): the benchmark's streams
MATLAB_RAND_SEED1 = [0.4170, 0.7203, 0.0001, 0.3023, 0.1468]


def test_noise_stream():
    x = noise(1, 1000)
    assert x.shape == (1000,) and np.all(np.abs(x) <= 0.5)
    np.testing.assert_allclose(x[:5] + 0.5, MATLAB_RAND_SEED1, rtol=0, atol=5e-5)


@pytest.mark.parametrize("source", ["builtin", "official"])
def test_rro_line_spectrum(source):
    rro = builtin_rro() if source == "builtin" else load_rro(shared_file("Data_RRO.txt"))
    amp = np.abs(np.fft.rfft(rro)) / P.SECTORS * 2 * 1e9  # nm per harmonic
    assert amp[0] < 1e-9 and amp[-1] < 1e-9
    assert np.allclose(amp[1:-1], 0.05, atol=1e-3 if source == "official" else 1e-12)
    assert np.var(rro) * 1e18 == pytest.approx(RRO_VARIANCE_NM2, rel=1e-2)


def test_rro_file_errors(tmp_path):
    with pytest.raises(ValidationError, match="no such RRO file"):
        load_rro(tmp_path / "missing.txt")
    bad = tmp_path / "bad.txt"
    bad.write_text("1,2,3")
    with pytest.raises(ValidationError, match="420"):
        load_rro(bad)


def test_spectra_shapes():
    w = design_grid(500)
    sp = disturbance_spectra(w)
    assert sp["d_p"].magnitude.shape == (1, 500)
    assert sp["d_f"].magnitude.shape == (9, 500)
    assert np.allclose(sp["rro"].magnitude, np.sqrt(0.26125))
    assert disturbance_spectra(w, [2, 3])["d_f"].magnitude.shape == (2, 500)
