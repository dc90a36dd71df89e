import numpy as np

from frdsynth.hdd import fm_pzt, fm_vcm
from frdsynth.hdd import params as P
from frdsynth.hdd.filters import DiscreteSS

from _hdd_shared import example_json


def test_filters_match_official_matrices():
    d = example_json()
    omega = np.linspace(1.0, np.pi / P.TS_FILTER, 3000)
    for name, built, n in (("Fm_vcm", fm_vcm(), 24), ("Fm_pzt", fm_pzt(), 10)):
        ref = DiscreteSS(*(np.atleast_2d(np.array(d[name][k], dtype=float)) for k in "ABCD"), d[name]["Ts"])
        assert built.A.shape == (n, n)
        assert abs(ref.Ts - P.TS_FILTER) < 1e-18
        h, h_ref = built.freq_response(omega), ref.freq_response(omega)
        assert np.max(np.abs(h - h_ref)) < 1e-10
        assert abs(built.freq_response(np.array([1e-9]))[0] - 1) < 1e-12  # DC gain 1
