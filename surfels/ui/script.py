"""The ``UI`` script command (Appendix A): open the web UI on this session.

``UI`` starts a UIApp over the running session (127.0.0.1, port 8080, or a free port
when 8080 is taken) and prints its address; the script goes on, and the page drives
the same session afterwards. In a session that already has a UI it prints the address.
"""

from __future__ import annotations

__all__ = ["ui"]


def ui(session, command) -> None:
    """UI: open (or show the address of) the web user interface of ``session``."""
    app = getattr(session, "ui", None)
    if app is None:
        from .app import UIApp

        try:
            app = UIApp(session=session, port=8080)
        except OSError:
            app = UIApp(session=session, port=0)
    session.echo(f"UI: {app.url}")
