"""The command reference is written once (surfels/script/docs.py): README's command tables
and ``surfels run --help-commands`` come from it, and every command has an entry."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from surfels.cli import app
from surfels.script import commands, docs, parse

README = Path(__file__).parents[2] / "README.md"
ROWS = docs.APPENDIX_A + docs.EXTENSIONS


def test_readme_tables_are_generated_from_the_specs():
    tables = docs.readme_tables(README.read_text(encoding="utf-8"))
    assert set(tables) == {"appendix-a", "extensions", "registered"}
    stale = [name for name, text in tables.items() if text != docs.markdown(name)]
    assert not stale, (f"README's command tables {stale} are stale: run "
                       "`python -m surfels.script.docs README.md`")


def test_a_stale_table_is_found_and_rewritten():
    text = README.read_text(encoding="utf-8")
    old = "| `FOCUS <k>` | focus system k (created empty if it does not exist) | `FOCUS 2` |"
    assert old in text
    edited = text.replace(old, "| `FOCUS <k>` | focus | `FOCUS 2` |")
    assert docs.readme_tables(edited)["appendix-a"] != docs.markdown("appendix-a")
    assert docs.update_readme(edited) == docs.update_readme(text)
    assert docs.readme_tables(docs.update_readme(edited))["appendix-a"] == docs.markdown("appendix-a")


def test_every_command_has_an_entry_and_every_entry_a_command():
    commands.load_registrars()
    known = set(commands.COMMANDS) | set(commands.PLUGINS)
    documented = {name for d in ROWS for name in d.names} | set(commands.HELP)
    assert known - documented == set(), "commands without an entry in surfels/script/docs.py"
    assert documented - known == set(), "entries of surfels/script/docs.py naming no command"


@pytest.mark.parametrize("doc", ROWS, ids=lambda d: d.syntax[0])
def test_each_example_parses_to_its_command(doc):
    (cmd,) = parse(doc.example, "docs.py")
    assert cmd.name in doc.names


def test_run_help_commands_lists_every_form():
    res = CliRunner().invoke(app, ["run", "--help-commands"])
    assert res.exit_code == 0, res.output
    lines = {line.strip() for line in res.output.splitlines()}
    forms = [form for d in ROWS + docs.registered() for form in d.syntax]
    assert len(forms) > 40 and [f for f in forms if f not in lines] == []
    assert "CLAMP x y z RADIUS r TO x y z STEPS n [TURN ax ay az ANGLE deg]" in lines


def test_the_readme_writer_rewrites_only_stale_files(tmp_path, capsys):
    path = tmp_path / "README.md"
    text = README.read_text(encoding="utf-8")
    path.write_text(text.replace("| `QUIT` |", "| `QUIT ` |"), encoding="utf-8")
    assert docs.main([str(path)]) == 0
    assert path.read_text(encoding="utf-8") == text
    assert "rewritten" in capsys.readouterr().out
    assert docs.main([str(path)]) == 0
    assert "up to date" in capsys.readouterr().out
