"""The ``frdsynth`` command line. Commands live in one module each; errors become one-line messages.

Exit status: 0 success, 1 failure (infeasible, unstable, verification or solver failure), 2 bad input,
3 a design that no check failed but that could not be verified on independent evidence (unverified).
"""

from __future__ import annotations

import os
import sys

import click

from ..errors import FrdsynthError, UnverifiedError, ValidationError


class _Group(click.Group):
    """Turns package errors into one line on stderr and an exit status, never a traceback."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except ValidationError as exc:
            click.echo(f"frdsynth: error: {exc}", err=True)
            sys.exit(2)
        except UnverifiedError as exc:
            click.echo(f"frdsynth: unverified: {exc}", err=True)
            sys.exit(3)
        except FrdsynthError as exc:
            click.echo(f"frdsynth: error: {exc}", err=True)
            sys.exit(1)
        except KeyboardInterrupt:
            click.echo("frdsynth: interrupted", err=True)
            sys.exit(130)
        except (click.exceptions.Exit, click.exceptions.Abort, click.ClickException, SystemExit):
            raise
        except Exception as exc:  # a bug: one line, the traceback only on request
            if os.environ.get("FRDSYNTH_DEBUG"):
                raise
            click.echo(f"frdsynth: internal error: {type(exc).__name__}: {exc} "
                       "(set FRDSYNTH_DEBUG=1 for the traceback)", err=True)
            sys.exit(1)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="frdsynth")
def main() -> None:
    """Data-driven robust controller synthesis from frequency response data."""


@main.group(cls=_Group)
def hdd() -> None:
    """The IEEJ dual-stage HDD benchmark: simulate, analyse and design."""


def _register() -> None:
    # each module adds its commands to `main` or `hdd`
    from . import design_commands, export_commands, hdd_commands, report_commands  # noqa: F401


_register()
