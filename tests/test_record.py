"""The design directory of :mod:`frdsynth.record`: which controller file a record's status names, the data
written beside a record that names them, and what an earlier run left there (set aside or removed)."""

from __future__ import annotations

import numpy as np
import pytest

from frdsynth.controller import Controller
from frdsynth.frd import FRD
from frdsynth.io.controller_json import load_controller
from frdsynth.io.frd_files import read_npz
from frdsynth.record import (
    CONTROLLER_FILE,
    DATA_FILE,
    ERROR_FILE,
    METRICS_FILE,
    REPORT_FILE,
    UNVERIFIED_CONTROLLER_FILE,
    controller_file,
    load_record,
    set_aside_stale,
    write_design,
    write_error,
)

TS = 1e-3
K = Controller.from_polynomials([1.0, -0.5], [[0.2, 0.1]], TS, ("u",))


def _record(status: str, data_file: str | None = None) -> dict:
    # the keys write_design reads; load_record checks the format only
    return {"format": "frdsynth.design/1", "status": status, "source": {"kind": "measured", "data_file": data_file}}


def _names(d) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_the_status_names_the_controller_file():
    assert controller_file("verified") == CONTROLLER_FILE
    assert controller_file("failed") == controller_file("unverified") == UNVERIFIED_CONTROLLER_FILE


def test_a_later_run_sets_the_earlier_outputs_aside(tmp_path):
    said = []
    assert write_design(tmp_path, K, _record("verified"), say=said.append) == tmp_path / CONTROLLER_FILE
    (tmp_path / REPORT_FILE).write_text("the first run's report")
    path = write_design(tmp_path, K, _record("failed"), say=said.append)
    assert path == tmp_path / UNVERIFIED_CONTROLLER_FILE
    assert _names(tmp_path) == sorted([UNVERIFIED_CONTROLLER_FILE, METRICS_FILE, f"{CONTROLLER_FILE}.stale",
                                       f"{REPORT_FILE}.stale"])
    assert said == [f"note: {tmp_path / CONTROLLER_FILE} is from an earlier run: renamed to {CONTROLLER_FILE}.stale",
                    f"note: {tmp_path / REPORT_FILE} is from an earlier run: renamed to {REPORT_FILE}.stale"]
    assert load_record(tmp_path)["status"] == "failed"
    assert load_controller(path).num.tolist() == K.num.tolist()
    # a design that could not be computed: the controller set aside, the record of the earlier run left
    set_aside_stale(tmp_path)
    assert UNVERIFIED_CONTROLLER_FILE not in _names(tmp_path) and METRICS_FILE in _names(tmp_path)


def test_a_fleet_directory_removes_what_contradicts_the_run(tmp_path):
    write_design(tmp_path, K, _record("verified"), set_aside=False)
    write_error(tmp_path, "InfeasibleError: no controller meets the bounds")
    assert _names(tmp_path) == [ERROR_FILE]
    assert (tmp_path / ERROR_FILE).read_text() == "InfeasibleError: no controller meets the bounds\n"
    write_design(tmp_path, K, _record("unverified"), set_aside=False)
    assert _names(tmp_path) == sorted([UNVERIFIED_CONTROLLER_FILE, METRICS_FILE])


def test_the_data_are_the_ones_the_record_names(tmp_path):
    omega = np.linspace(1.0, 100.0, 5)
    frd = FRD(omega, np.ones((1, 1, 5), dtype=complex), TS, ("p1",), ("u",))
    write_design(tmp_path, K, _record("verified", DATA_FILE), data=frd)
    assert np.array_equal(read_npz(tmp_path / DATA_FILE).response, frd.response)
    with pytest.raises(ValueError, match="data_file"):
        write_design(tmp_path, K, _record("verified"), data=frd)
    with pytest.raises(ValueError, match="data_file"):
        write_design(tmp_path, K, _record("verified", DATA_FILE))
