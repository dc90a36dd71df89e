"""``frdsynth export``: a controller file to SOS JSON, C99, MATLAB .mat, python-control or JSON."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .app import main

TARGETS = ("json", "sos", "c", "mat", "python-control")


@main.command("export")
@click.argument("controller", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--to", "target", type=click.Choice(TARGETS), required=True, help="Output format.")
@click.option(
    "--out",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Output file (for c: the base name of NAME.h and NAME.c). Default: json, sos and "
    "python-control print to stdout; c and mat are written next to CONTROLLER with its stem.",
)
@click.option("--prefix", default="frdsynth_ctrl", show_default=True, help="C name prefix (--to c).")
def export(controller: Path, target: str, out: Path | None, prefix: str) -> None:
    """Export the controller file CONTROLLER (frdsynth.controller/1 JSON) for firmware or MATLAB."""
    from .. import export as ex
    from ..io.controller_json import controller_to_dict, load_controller
    from ..io.files import atomic_write_text, check_output_file

    if out is not None:
        check_output_file(out, "--out")
    elif target in ("c", "mat"):
        check_output_file(controller.with_suffix(".mat" if target == "mat" else ".h"), "default output file")
    ctrl = load_controller(controller)
    source = controller.name
    if ctrl.rro_learning is not None and target in ("sos", "mat", "python-control"):
        # stderr, so that a printed export stays a clean file
        click.echo(f"note: the controller's rro_learning table ({ctrl.rro_learning.harmonics.size} harmonics) is not "
                   f"part of the {target} export: only the feedback paths are (--to c or json keep it)", err=True)
    if target in ("json", "sos", "python-control"):
        if target == "json":
            text = json.dumps(controller_to_dict(ctrl), indent=2) + "\n"
        elif target == "sos":
            text = ex.sos_json(ctrl)
        else:
            text = ex.python_snippet(ctrl, source=source)
        if out is None:
            click.echo(text, nl=False)
        else:
            atomic_write_text(out, text)
            click.echo(f"wrote {out}")
        return
    if target == "c":
        h_path, c_path = ex.write_c(ctrl, out or controller.with_suffix(""), prefix=prefix, source=source)
        click.echo(f"wrote {h_path} and {c_path}")
        return
    path = out or controller.with_suffix(".mat")
    ex.write_mat(ctrl, path)
    click.echo(f"wrote {path}")
