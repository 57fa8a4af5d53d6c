"""`surfels run` of a script with `UI` keeps the UI serving after the script (until Ctrl-C)."""

from __future__ import annotations

import pytest
from typer.testing import CliRunner

from surfels.cli import app

pytest.importorskip("viser")


@pytest.fixture
def served(monkeypatch):
    """Replace UIApp.serve_forever (which blocks until Ctrl-C) by a recorder that then
    behaves like Ctrl-C: the UI closes. Also records every UIApp.close."""
    from surfels.ui.app import UIApp

    calls = {"serve": [], "close": []}
    real_close = UIApp.close

    def serve_forever(self):
        calls["serve"].append({k: v.n for k, v in self.session.systems.items()})
        self.close()

    def close(self):
        calls["close"].append(self)
        real_close(self)

    monkeypatch.setattr(UIApp, "serve_forever", serve_forever)
    monkeypatch.setattr(UIApp, "close", close)
    return calls


def _run(tmp_path, text):
    script = tmp_path / "s.surf"
    script.write_text(text)
    return CliRunner().invoke(app, ["run", str(script), "--quiet"])


def test_script_with_ui_serves_after_its_last_command(tmp_path, served):
    r = _run(tmp_path, "DEFAULT s=1\nUI\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 2\n")
    assert r.exit_code == 0, r.output
    assert len(served["serve"]) == 1
    assert served["serve"][0][1] == 100 and served["serve"][0][2] > 0  # the whole script ran
    assert len(served["close"]) == 1
    assert "serving http://127.0.0.1:" in r.output


def test_script_without_ui_or_ending_in_quit_does_not_serve(tmp_path, served):
    r = _run(tmp_path, "DEFAULT s=1\nPARTICLE NUMBER\n")
    assert r.exit_code == 0 and r.stdout.split() == ["100"]
    assert served["serve"] == [] and served["close"] == []
    r = _run(tmp_path, "UI\nDEFAULT s=1\nQUIT\n")
    assert r.exit_code == 0, r.output
    assert served["serve"] == [] and len(served["close"]) == 1


def test_failing_script_closes_its_ui(tmp_path, served):
    r = _run(tmp_path, 'UI\nLOAD "missing.ply"\n')
    assert r.exit_code == 1 and "missing.ply" in r.output
    assert served["serve"] == [] and len(served["close"]) == 1
