"""The C export of a controller with RRO learning: the table and its per-period update, against Python."""

import shutil
import subprocess
from dataclasses import replace

import numpy as np
import pytest
from scipy import signal

from frdsynth.export.c_code import c_sources, write_c
from frdsynth.export.sos import controller_sos
from frdsynth.hdd.examples import example_controller
from frdsynth.io.controller_json import controller_from_dict, controller_to_dict
from frdsynth.periodic.law import LearningLaw, run_reference

DRIVER = r"""
#include <stdio.h>
#include "ctrl.h"
int main(void)
{
    k_state s;
    k_rro_state r;
    double e, u[K_N_OUTPUTS];
    k_init(&s);
    k_rro_init(&r);
    while (scanf("%lf", &e) == 1) {
        double ep = k_rro_step(&r, e);
        k_step(&s, ep, u);
        printf("%.17g %.17g %.17g\n", ep, u[0], u[1]);
    }
    return 0;
}
"""


def _learning_controller():
    rng = np.random.default_rng(7)
    h = np.array([1, 2, 7, 50, 120, 209])
    law = LearningLaw(420, h, rng.standard_normal(h.size) * 0.4 + 1j * rng.standard_normal(h.size) * 0.3)
    return replace(example_controller(), rro_learning=law)


def test_rro_block_survives_the_controller_file():
    ctrl = _learning_controller()
    back = controller_from_dict(controller_to_dict(ctrl))
    np.testing.assert_array_equal(back.rro_learning.harmonics, ctrl.rro_learning.harmonics)
    np.testing.assert_array_equal(back.rro_learning.gain, ctrl.rro_learning.gain)


def test_no_learning_no_rro_code():
    header, src = c_sources(example_controller(), prefix="k")
    assert "rro_" not in header and "rro_" not in src


@pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc is not installed")
def test_c_rro_table_matches_the_law(tmp_path):
    ctrl = _learning_controller()
    _, c_path = write_c(ctrl, tmp_path / "ctrl.c", prefix="k")
    (tmp_path / "driver.c").write_text(DRIVER)
    exe = tmp_path / "driver"
    cc = subprocess.run(["gcc", "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-o", str(exe),
                         str(tmp_path / "driver.c"), str(c_path)], capture_output=True, text=True)
    assert cc.returncode == 0, cc.stderr
    rng = np.random.default_rng(8)
    periodic = np.tile(rng.standard_normal(420), 6)
    e = periodic + 0.3 * rng.standard_normal(periodic.size)
    e = e[: 6 * 420 - 11]  # ends within a period
    run = subprocess.run([str(exe)], input="\n".join(repr(float(v)) for v in e), capture_output=True, text=True,
                         check=True)
    out = np.loadtxt(run.stdout.splitlines(), ndmin=2)
    # the law with e given (no loop): e'(k) = e(k) - c[k mod 420], table from e' once per period
    _, ep = run_reference(np.zeros((1, 1)), [0.0], [0.0], 0.0, ctrl.rro_learning, e)
    assert np.abs(ep - e).max() > 0.1  # the table did act
    np.testing.assert_allclose(out[:, 0], ep, rtol=0, atol=1e-11 * np.abs(ep).max())
    u = np.column_stack([signal.sosfilt(s, ep) for s in controller_sos(ctrl).values()])
    np.testing.assert_allclose(out[:, 1:], u, rtol=0, atol=1e-9 * np.abs(u).max())


def test_cli_export_keeps_or_names_the_table(tmp_path):
    from click.testing import CliRunner

    from frdsynth.cli import main
    from frdsynth.io.controller_json import save_controller

    src = tmp_path / "k.json"
    save_controller(_learning_controller(), src)
    res = CliRunner().invoke(main, ["export", str(src), "--to", "json", "--out", str(tmp_path / "n.json")])
    assert res.exit_code == 0 and "rro_learning" in (tmp_path / "n.json").read_text()
    res = CliRunner().invoke(main, ["export", str(src), "--to", "sos", "--out", str(tmp_path / "s.json")])
    assert res.exit_code == 0 and "not part of the sos export" in res.output
    res = CliRunner().invoke(main, ["export", str(src), "--to", "c", "--out", str(tmp_path / "k")])
    assert res.exit_code == 0 and "k_rro_step" not in (tmp_path / "k.c").read_text()
    assert "frdsynth_ctrl_rro_step" in (tmp_path / "k.c").read_text()
