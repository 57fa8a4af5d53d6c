"""``surfels ui [SCRIPT]``: the interactive web UI (viser) on 127.0.0.1 by default."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .main import app


@app.command(short_help="The interactive web UI (viser), on 127.0.0.1 by default.")
def ui(
    script: Optional[Path] = typer.Argument(None, metavar="SCRIPT",
                                            help="script to run first (.surf)"),
    host: str = typer.Option("127.0.0.1", "--host", help="interface to bind (0.0.0.0: every one)"),
    port: int = typer.Option(8080, "--port", min=0, max=65535, help="TCP port (0: a free one)"),
) -> None:
    """Open the interactive environment in the browser: menus, mouse picking, tools, morph."""
    from ..errors import SurfelsError

    if script is not None:
        from ..io.paths import regular_file

        regular_file(script, "script")
    from ..ui import serve

    try:
        server = serve(script, host=host, port=port)
    except OSError as exc:
        raise SurfelsError(f"cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    print(f"surfels ui: serving {server.url}  (Ctrl-C stops)", flush=True)
    server.serve_forever()
