import numpy as np
import pytest

from frdsynth.errors import ValidationError
from frdsynth.hdd import CASES, RRO_VARIANCE_NM2, TS, design_grid, resolve_cases
from frdsynth.hdd import params as P


def test_timing_and_counts():
    assert TS == pytest.approx(1 / 50400)
    assert P.N_FAST == 1_108_801
    assert P.N_SKIP_FAST == 100_800
    assert P.N_WINDOW_FAST == 1_008_000
    assert RRO_VARIANCE_NM2 == pytest.approx(0.26125)


def test_cases():
    assert [c.number for c in CASES] == list(range(1, 10))
    assert [c.temperature for c in CASES] == ["LT", "RT", "HT"] * 3
    assert [c.pzt_gain for c in CASES] == [1.0] * 3 + [1.05] * 3 + [0.95] * 3
    assert resolve_cases([9, 1])[0].number == 9
    for bad in (0, 10, "x", 1.5):
        with pytest.raises(ValidationError, match="unknown case"):
            resolve_cases([bad])


def test_design_grid():
    w = design_grid(300)
    assert w.size == 300 and w[0] > 0
    assert w[-1] == pytest.approx(np.pi / TS)
    assert np.allclose(np.diff(w), w[0])
