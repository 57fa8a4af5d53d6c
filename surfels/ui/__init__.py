"""The interactive web UI (thesis §6.1-6.2) on viser: ``UIApp`` and ``serve``.

Imports viser only when a UIApp is made, so ``import surfels`` stays fast.
"""

from __future__ import annotations

__all__ = ["UIApp", "serve"]


def __getattr__(name):
    if name == "UIApp":
        from .app import UIApp

        return UIApp
    raise AttributeError(name)


def serve(script=None, host: str = "127.0.0.1", port: int = 8080, session=None):
    """Start the UI (running ``script`` first, if given) and return the running ``UIApp``."""
    from .app import UIApp

    app = UIApp(session=session, host=host, port=port)
    if script is not None:
        from pathlib import Path

        path = Path(script).expanduser().resolve()
        app.submit(f'SCRIPT "{path}"')
    return app
