"""``frdsynth report DIR``: the HTML design report of a design directory."""

from __future__ import annotations

from pathlib import Path

import click

from .app import IntAtLeast, main


@main.command("report")
@click.argument("directory", type=click.Path(exists=True, file_okay=False))
@click.option("--points", "n_freq", default=2000, show_default=True, type=IntAtLeast(10),
              help="Frequencies of the Bode plots (log grid, 10 Hz .. 25.2 kHz).")
def report(directory: str, n_freq: int) -> None:
    """Write DIRECTORY/report.html from the design in DIRECTORY (controller.json, or
    controller.unverified.json, and metrics.json), self-contained (opens offline), and print its path."""
    from ..io.files import check_output_file
    from ..record import REPORT_FILE
    from ..report.html import render_report

    check_output_file(Path(directory) / REPORT_FILE, "report")
    click.echo(str(render_report(directory, n_freq=n_freq)))
