"""``surfels ui [SCRIPT]``: the interactive web UI (viser) on 127.0.0.1 by default."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from . import app


@app.command()
def ui(
    script: Optional[Path] = typer.Argument(None, help="script to run first (.surf)"),
    host: str = typer.Option("127.0.0.1", "--host", help="interface to bind (0.0.0.0: every one)"),
    port: int = typer.Option(8080, "--port", help="TCP port (0: a free one)"),
) -> None:
    """Open the interactive environment in the browser: menus, mouse picking, tools, morph."""
    if script is not None and not script.is_file():
        typer.echo(f"surfels ui: {script}: no such script file", err=True)
        raise typer.Exit(2)
    if not 0 <= port <= 65535:
        typer.echo(f"surfels ui: port must be 0..65535, got {port}", err=True)
        raise typer.Exit(2)
    from ..ui import serve

    try:
        server = serve(script, host=host, port=port)
    except OSError as exc:
        typer.echo(f"surfels ui: cannot listen on {host}:{port}: {exc.strerror or exc}", err=True)
        raise typer.Exit(2) from None
    typer.echo(f"surfels ui: serving {server.url}  (Ctrl-C stops)", err=False)
    server.serve_forever()
