"""The UI script command and the server's defaults (no browser needed)."""

from __future__ import annotations

import pytest

from surfels.errors import SurfelsError

pytest.importorskip("viser")


def test_ui_command_opens_one_ui_on_localhost():
    from surfels.session import Session
    from surfels.ui.app import UIApp

    s = Session()
    s.run_string("DEFAULT s=1\nUI")
    try:
        assert isinstance(s.ui, UIApp) and s.ui.host == "127.0.0.1"
        first = s.ui
        s.run_string("UI")
        assert s.ui is first
        assert f"UI: {first.url}" in first.console.text()
        first.submit("PARTICLE NUMBER")                      # the page drives this session
        assert first.wait_idle(30)
        assert first.console.text().splitlines()[-1] == "100"
    finally:
        s.ui.close()


def test_history_save_is_atomic_and_replays(tmp_path):
    from surfels.session import Session
    from surfels.ui.app import UIApp

    app = UIApp(port=0)
    try:
        for line in ("DEFAULT s=1", "HIGHLIGHT 0 0 0 SIZE = 3", "PARTICLE DELETE", "FOCUS 2",
                     "MAKE_SPHERE s=1 RADIUS_EQUAL 3"):
            app.submit(line)
        assert app.wait_idle(60)
        out = app.save_history(tmp_path / "h.surf")
        assert [p.name for p in tmp_path.iterdir()] == ["h.surf"]
        replay = Session()
        replay.run_script(out)
        assert {k: v.n for k, v in replay.systems.items()} == \
            {k: v.n for k, v in app.session.systems.items()}
        deep = app.save_history(tmp_path / "new" / "folders" / "h.surf")   # created
        assert deep.read_text() == out.read_text()
        (tmp_path / "file").write_text("x")
        with pytest.raises(SurfelsError):
            app.save_history(tmp_path / "file" / "h.surf")   # a file is in the way
    finally:
        app.close()


def test_one_default_of_settle_steps_for_the_cli_and_the_ui():
    import inspect

    import typer

    from surfels.cli import app as cli
    from surfels.ui.app import UIApp
    from surfels.volume import sample_volume

    default = inspect.signature(sample_volume).parameters["iterations"].default
    sample = typer.main.get_command(cli).commands["sample"]
    cli_default = next(p.default for p in sample.params if p.name == "iterations")
    app = UIApp(port=0)
    try:
        assert app.panels.vol_iters.value == default == cli_default
    finally:
        app.close()


def test_numbers_in_commands_keep_six_significant_digits():
    from surfels.ui.app import _fmt, _vec

    assert _fmt(0.1 + 0.2) == "0.3" and _fmt(-0.0) == "0" and _fmt(-1e-30) == "-1e-30"
    assert _fmt(123456789.0) == "1.23457e+08" and _fmt(2.0) == "2"
    assert _vec([1 / 3, -0.0, 1e-7]) == "0.333333 0 1e-07"
