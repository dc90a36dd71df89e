"""The ``frdsynth`` command group and what every command shares: its output (:func:`say`), its options,
its exit status (:func:`conclude`); errors become one-line messages.

Exit status: 0 success, 1 failure (infeasible, unstable, verification or solver failure), 2 bad input
(including usage errors: an unknown option, a value out of range), 3 a design that no check failed but
that could not be verified on independent evidence (unverified).

Every error is one line on stderr, ``frdsynth: error: <message>``; usage errors add
``(see 'frdsynth <command> --help')``.
"""

from __future__ import annotations

import os
import sys

import click

from .. import __version__
from ..errors import FrdsynthError, UnverifiedError, ValidationError, VerificationError

_QUIET = "frdsynth.quiet"
_RESULTS = "frdsynth.results"
# under --quiet these lines still print (see `say`)
RESULT_PREFIXES = ("wrote ", "worst: ", "note: ")


def say(line: str, *, result: bool | None = None) -> None:
    """Print one line of a command's output on stdout (flushed at once: progress shows while the work
    goes on).

    Under the global ``--quiet`` only results print: lines with ``result=True``, or, by default
    (``result=None``), lines starting with one of ``RESULT_PREFIXES`` (``wrote ...``, ``worst: ...``,
    ``note: ...``, e.g. an earlier run's outputs set aside) and every line from the first empty line
    on (a command opens its closing results table with an empty line). ``result=False`` marks a progress
    line. Outside a command (no click context) every line prints.
    """
    ctx = click.get_current_context(silent=True)
    if ctx is not None and ctx.meta.get(_QUIET):
        if result is None:
            if line == "":
                ctx.meta[_RESULTS] = True
            result = ctx.meta.get(_RESULTS, False) or line.startswith(RESULT_PREFIXES)
        if not result:
            return
    click.echo(line)
    sys.stdout.flush()


def conclude(verification, what: str) -> None:
    """End a command with the exit status of its checks: return when every check passed; raise
    ``VerificationError`` (exit 1) when one failed, ``UnverifiedError`` (exit 3) when none failed but one
    could not be decided; the message names ``what`` (e.g. "the design") and the first such check."""
    if verification.passed:
        return
    from ..verify import CheckStatus

    bad = verification.failures()[0]
    if verification.status is CheckStatus.FAILED:
        raise VerificationError(f"{what} failed verification: {bad.name} ({bad.detail})")
    raise UnverifiedError(f"{what} could not be verified: {bad.name} ({bad.detail})")


allow_pickle_option = click.option(
    "--allow-pickle", is_flag=True,
    help="Read .pkl/.pickle FRD files (python-control objects). Unpickling runs code from the file: "
         "only for files you trust.")


def map_channels_option(whose: str):
    """``--map-channels C=D,...``: the controller channel C acts on the data's channel D."""
    return click.option(
        "--map-channels", "map_channels", multiple=True, metavar="CTRL=DATA[,...]",
        help=f"Apply the {whose} channel CTRL to the data's channel DATA (e.g. vcm=motor), for channels "
             "named differently; without it the names must agree.")


def parse_channel_map(values) -> dict[str, str]:
    """``("vcm=motor", "pzt=piezo,x=y")`` -> ``{"vcm": "motor", "pzt": "piezo", "x": "y"}``; a malformed
    pair or a channel named twice is a one-line ``ValidationError``."""
    out: dict[str, str] = {}
    targets: set[str] = set()
    for value in values:
        for pair in value.split(","):
            ctrl, sep, data = (v.strip() for v in pair.partition("="))
            if not (sep and ctrl and data):
                raise ValidationError(f"--map-channels: {pair.strip()!r} is not CTRL=DATA (e.g. vcm=motor)")
            if ctrl in out or data in targets:
                raise ValidationError(f"--map-channels: {pair.strip()!r} maps a channel a second time")
            out[ctrl] = data
            targets.add(data)
    return out


class IntAtLeast(click.IntRange):
    """An integer option of at least ``minimum``; anything else is refused with one line such as
    ``--order must be a positive integer (got 0)``. The range shows in ``--help`` (``x>=1``)."""

    def __init__(self, minimum: int):
        super().__init__(min=minimum)

    def _wanted(self) -> str:
        return {0: "a non-negative integer", 1: "a positive integer"}.get(self.min, f"an integer >= {self.min}")

    def convert(self, value, param, ctx):
        try:
            return super().convert(value, param, ctx)
        except click.BadParameter:
            raise _OptionValueError(f"must be {self._wanted()} (got {value})", ctx=ctx, param=param) from None


class _OptionValueError(click.BadParameter):
    """A bad option value, formatted ``--order must be ...`` (the option's names, then the message)."""

    def format_message(self) -> str:
        if self.param is None:
            return self.message
        names = "/".join(getattr(self.param, "opts", ()) or [self.param.name or "value"])
        return f"{names} {self.message}"


def _command_path(ctx: click.Context | None) -> str:
    """``frdsynth hdd design``, whatever name the program was started under."""
    names = []
    while ctx is not None:
        names.append(ctx.info_name or "")
        ctx = ctx.parent
    return " ".join(["frdsynth", *[n for n in reversed(names[:-1]) if n]])


def _usage_exit(exc: click.UsageError):
    """One line for a usage error: ``frdsynth: error: <message> (see 'frdsynth <command> --help')``."""
    message = " ".join(exc.format_message().split()).removesuffix(".")
    click.echo(f"frdsynth: error: {message} (see '{_command_path(exc.ctx)} --help')", err=True)
    sys.exit(2)


class _Group(click.Group):
    """Turns package errors into one line on stderr and an exit status, never a traceback; usage errors
    too (click would print the usage, a hint and the message on four lines)."""

    def make_context(self, info_name, args, parent=None, **extra):
        try:
            return super().make_context(info_name, args, parent=parent, **extra)
        except click.exceptions.NoArgsIsHelpError:
            raise  # ``frdsynth`` alone: the help text
        except click.UsageError as exc:
            _usage_exit(exc)

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except click.exceptions.NoArgsIsHelpError:
            raise
        except click.UsageError as exc:
            _usage_exit(exc)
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
            _ignore_more_interrupts()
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


def _ignore_more_interrupts() -> None:
    """After the first Ctrl-C, further ones would only interrupt the clean-up: ignore them."""
    import signal
    import threading

    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
# the version from the package itself: looking it up in the installed metadata costs a tenth of a second
@click.version_option(version=__version__, message="frdsynth %(version)s")
@click.option("--quiet", "-q", is_flag=True,
              help="No progress lines: only results (tables, 'wrote ...' lines) and errors.")
@click.pass_context
def main(ctx: click.Context, quiet: bool) -> None:
    """Data-driven robust controller synthesis from frequency response data."""
    ctx.meta[_QUIET] = quiet


@main.group(cls=_Group)
def hdd() -> None:
    """The IEEJ dual-stage HDD benchmark: simulate, analyse and design."""

