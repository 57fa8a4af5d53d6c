"""The Morph folder's eps input runs CORRESPOND EPS through the session (echoed, recorded)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

pytest.importorskip("viser")


def _page_sets(handle, value) -> None:
    """What viser does when the page changes an input: set the value, run its callbacks."""
    handle.value = value
    event = SimpleNamespace(client=object(), client_id=1, target=handle)
    for cb in handle._impl.update_cb:
        cb(event)


def test_eps_input_issues_the_command_and_follows_the_session():
    from surfels.ui.app import UIApp

    app = UIApp(port=0)
    try:
        box = app.panels.eps
        assert box.value == app.session.morph_epsilon == 0.03
        _page_sets(box, 0.08)
        assert app.wait_idle(30)
        assert app.session.morph_epsilon == 0.08
        assert app.session.history[-1].startswith("CORRESPOND EPS 0.08")
        assert "> CORRESPOND EPS 0.08" in app.console.text()
        _page_sets(box, 3.0)                                # refused: the session keeps 0.08
        assert app.wait_idle(30)
        assert app.session.morph_epsilon == 0.08 and "(0, 1]" in app.last_error
        assert box.value == 0.08                            # and the input shows it again
        app.submit("CORRESPOND EPS 0.2")                    # typed in the console
        assert app.wait_idle(30)
        assert box.value == 0.2
        box.value = 0.5                                     # the server setting it: no command
        for cb in box._impl.update_cb:
            cb(SimpleNamespace(client=None, client_id=None, target=box))
        assert app.wait_idle(30) and app.session.morph_epsilon == 0.2
    finally:
        app.close()


def test_eps_typed_in_the_page(ui):
    from surfels.ui.panels import EPS_LABEL

    ui.page.get_by_text("Morph", exact=True).first.scroll_into_view_if_needed()
    ui.fill(EPS_LABEL, "0.05")
    ui.idle()
    assert ui.app.session.morph_epsilon == 0.05
    assert ui.app.session.history[-1] == "CORRESPOND EPS 0.05"
    ui.wait_text("> CORRESPOND EPS 0.05")                  # echoed in the page's console
