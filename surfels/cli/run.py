"""``surfels run SCRIPT``: the Appendix A script language (``surfels info`` is in info.py)."""

from __future__ import annotations

import sys
from pathlib import Path

import typer

from .main import app


def _help_commands(value: bool) -> None:
    """``--help-commands``: print every script command (``surfels.script.docs``) and exit."""
    if value:
        from ..script.docs import plain_text

        print(plain_text(), end="")
        raise typer.Exit()


@app.command(short_help="Run a script of the Appendix A language.")
def run(
    script: Path = typer.Argument(..., metavar="SCRIPT",
                                  help="script file in the Appendix A language (.surf)"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bars"),
    help_commands: bool = typer.Option(False, "--help-commands", is_eager=True,
                                       callback=_help_commands, expose_value=False,
                                       help="list every script command and exit"),
) -> None:
    """Run a script. Relative file names in it resolve against the script's folder.

    Exits 0 on success; on the first error prints FILE:LINE:COL: message and exits 1.
    Output of commands (PARTICLE NUMBER) goes to stdout, progress bars to stderr.
    A script that ran `UI` keeps its web UI serving after its last line, until Ctrl-C
    (unless it ended with QUIT).
    """
    from rich.console import Console

    from ..session import Session
    from .progress import command_bars

    progress = None if quiet else command_bars(Console(stderr=True))
    session = Session(stdout=sys.stdout, progress=progress)
    try:
        session.run_script(script)
    except BaseException:
        _close_ui(session)
        raise  # the command group prints it as one line
    ui = session.ui
    if ui is None:
        return
    if session.quit_requested:
        _close_ui(session)
        return
    print(f"surfels run: the script opened the UI: serving {ui.url}  (Ctrl-C stops)",
          file=sys.stderr, flush=True)
    ui.serve_forever()


def _close_ui(session) -> None:
    """Stop the web UI a script started (if any)."""
    ui = session.ui
    if ui is not None:
        session.ui = None
        ui.close()
