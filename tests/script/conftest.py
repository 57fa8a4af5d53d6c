import pytest

from surfels import session
from surfels.script import commands


def isolate_plugins(monkeypatch):
    """Only the script language's own commands and PLY files: every plug-in command points
    at a module that does not exist, and nothing registered by other modules is seen, so
    these tests neither depend on nor import the modules that build the rest."""
    monkeypatch.setattr(commands, "REGISTRARS", [])
    own = {k: v for k, v in commands.COMMANDS.items() if v.__module__ == commands.__name__}
    monkeypatch.setattr(commands, "COMMANDS", own)
    monkeypatch.setattr(session, "LOADERS", {".ply": session.LOADERS[".ply"]})
    monkeypatch.setattr(session, "SAVERS", {".ply": session.SAVERS[".ply"]})
    plugins = {name: f"surfels._not_built_{i}:handler" for i, name in enumerate(commands.PLUGINS)}
    monkeypatch.setattr(commands, "PLUGINS", plugins)
    return plugins


@pytest.fixture
def unbuilt(monkeypatch):
    return isolate_plugins(monkeypatch)
