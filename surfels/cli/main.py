"""The ``surfels`` command group itself: the typer ``app`` every subcommand module of
this package registers on, the exit statuses and the one-line error report (the
conventions of ``surfels/cli/__init__.py``)."""

from __future__ import annotations

import re
import sys

import typer
from typer.core import TyperCommand, TyperGroup

from ..errors import one_line

try:  # typer >= 0.20 vendors its own click; its exceptions are not click's
    from typer import _click as click
except ImportError:  # pragma: no cover - older typer runs on click itself
    import click
try:
    from typer.exceptions import Abort as _Abort
except ImportError:  # pragma: no cover
    _Abort = click.exceptions.Abort

EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_NOT_CONVERGED = 3
EXIT_INTERRUPTED = 130


def _fail(message: str, code: int) -> int:
    print(one_line(message), file=sys.stderr, flush=True)
    return code


def _error_code(exc: BaseException) -> int:
    """Print the one-line message of an exception raised by a command; its exit status."""
    from ..errors import SurfelsError

    if isinstance(exc, click.exceptions.UsageError):
        ctx = exc.ctx
        path = ctx.command_path if ctx is not None else "surfels"
        return _fail(f"error: {path}: {exc.format_message()} (see '{path} -h')", EXIT_USAGE)
    if isinstance(exc, click.exceptions.ClickException):
        return _fail(f"error: {exc.format_message()}", exc.exit_code or EXIT_FAILURE)
    if isinstance(exc, (KeyboardInterrupt, _Abort)):
        return _fail("interrupted", EXIT_INTERRUPTED)
    if isinstance(exc, SurfelsError):
        return _fail(f"error: {exc}", EXIT_FAILURE)
    if isinstance(exc, MemoryError):
        return _fail("error: not enough memory for this command", EXIT_FAILURE)
    if isinstance(exc, OSError):  # disk full, permissions, ...: the OS's words and the file
        what = exc.strerror or str(exc)
        where = f": {exc.filename}" if exc.filename else ""
        return _fail(f"error: {what}{where}", EXIT_FAILURE)
    where = next((n[len("surfels: while running "):] for n in getattr(exc, "__notes__", ())
                  if n.startswith("surfels: while running ")), None)
    return _fail(f"error: {where + ': ' if where else ''}internal error {type(exc).__name__}: "
                 f"{exc} (please report it)", EXIT_FAILURE)


class SurfelsGroup(TyperGroup):
    """The command group: runs a command and turns whatever it raises into one line on
    stderr and the exit status of the conventions above (CliRunner goes through here too)."""

    def main(self, args=None, prog_name=None, complete_var=None, standalone_mode=True,
             **extra):
        from ..io.atomic import install_sigterm_cleanup

        install_sigterm_cleanup()
        try:
            code = super().main(args=args, prog_name=prog_name or "surfels",
                                complete_var=complete_var, standalone_mode=False, **extra)
        except BaseException as exc:  # noqa: BLE001 - every failure becomes one line
            if isinstance(exc, SystemExit):
                raise
            code = _error_code(exc)
        code = code if isinstance(code, int) else 0
        if standalone_mode:
            sys.exit(code)
        return code


class SurfelsCommand(TyperCommand):
    """A command whose usage line names its arguments the usual way (``INPUT OUTPUT``,
    ``[SCRIPT]``, ``INPUT...``), not typer's ``{INPUT} {OUTPUT}``."""

    def collect_usage_pieces(self, ctx) -> list[str]:
        return [re.sub(r"^\{(.*)\}(\.\.\.)?$", r"\1\2", piece)
                for piece in super().collect_usage_pieces(ctx)]


class _Typer(typer.Typer):
    def command(self, *args, cls=None, **kwargs):
        return super().command(*args, cls=cls or SurfelsCommand, **kwargs)


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import PackageNotFoundError, version

        try:
            v = version("surfels")
        except PackageNotFoundError:  # pragma: no cover - running from a source tree
            v = "unknown (not installed)"
        typer.echo(f"surfels {v}")
        raise typer.Exit(0)


app = _Typer(
    name="surfels",
    cls=SurfelsGroup,
    help="Topology-free 3D surface modeling and morphing with oriented particles.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"], "max_content_width": 100},
)


@app.callback()
def _main(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                 help="print the version and exit"),
) -> None:
    """Topology-free 3D surface modeling and morphing with oriented particles.

    Exit status: 0 success, 1 failure, 2 usage error, 3 a morph that did not converge
    within --max-iterations, 130 interrupted. Every failure prints one line on stderr.
    """
