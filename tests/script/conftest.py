import pytest

from surfels.script import commands


@pytest.fixture
def unbuilt(monkeypatch):
    """Point every plug-in command at a module that does not exist, so the tests of the
    script language do not depend on (or import) the modules that build them."""
    for name in list(commands.PLUGINS):
        monkeypatch.setitem(commands.PLUGINS, name, f"surfels._not_built_{abs(hash(name))}:handler")
        monkeypatch.delitem(commands.COMMANDS, name, raising=False)
    return commands.PLUGINS
