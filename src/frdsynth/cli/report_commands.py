"""``frdsynth report DIR``: the HTML design report of a design directory."""

from __future__ import annotations

import click

from . import main


@main.command("report")
@click.argument("directory", type=click.Path(file_okay=False))
@click.option("--points", "n_freq", default=2000, show_default=True, type=click.IntRange(min=10),
              help="Frequencies of the Bode plots (log grid, 10 Hz .. 25.2 kHz).")
def report(directory: str, n_freq: int) -> None:
    """Write DIRECTORY/report.html from DIRECTORY/controller.json and metrics.json (self-contained,
    opens offline) and print its path."""
    from ..report.html import render_report

    click.echo(str(render_report(directory, n_freq=n_freq)))
