"""README's "Script language" section stays true: its example runs, every command of
the grammar is documented, and every example in its tables parses to that command."""

from __future__ import annotations

import io
import re
from pathlib import Path

import pytest

import surfels
from surfels.script import parse
from surfels.script.parser import builtin_command_words

README = Path(__file__).parents[2] / "README.md"


def _section() -> str:
    text = README.read_text()
    start = text.index("## Script language")
    end = text.find("\n## ", start + 1)
    return text[start:] if end < 0 else text[start:end]


def _rows():
    for line in _section().splitlines():
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        if len(cells) == 3 and cells[2].startswith("`"):
            yield cells[0].replace("\\|", "|"), cells[2].strip("`")


def _words(syntax: str) -> set[str]:
    """First word of every `code span` of a syntax cell."""
    return {span.split()[0].upper() for span in re.findall(r"`([^`]+)`", syntax)}


def test_readme_example_runs(tmp_path, unbuilt):
    block = re.search(r"```surf\n(.*?)```", _section(), re.S).group(1)
    (tmp_path / "sphere.surf").write_text(block)
    out = io.StringIO()
    s = surfels.run_script(tmp_path / "sphere.surf", stdout=out)
    torus = surfels.load(tmp_path / "torus.ply")
    sphere = surfels.load(tmp_path / "sphere.ply")
    assert out.getvalue().split() == [str(torus.n)]
    assert sphere.n == s.systems[1].n and 0 < sphere.n < surfels.sphere(4, 1).n  # a hole


def test_every_command_word_is_documented():
    documented = set().union(*(_words(syntax) for syntax, _ in _rows()))
    assert set(builtin_command_words()) <= documented


@pytest.mark.parametrize("syntax, example", list(_rows()))
def test_table_examples_parse_to_their_command(syntax, example):
    cmds = parse(example, "README.md")
    assert len(cmds) == 1
    assert cmds[0].name.split()[0] in _words(syntax)
