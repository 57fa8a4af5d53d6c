"""One table of file suffixes (issue 18): ``surfels.io.formats.FORMATS``, and every reader,
writer and message takes its endings from it."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

from surfels.io import formats
from surfels.io.formats import FORMATS, KINDS, suffix_of, suffixes

PACKAGE = Path(formats.__file__).resolve().parents[1]
SUFFIX = re.compile(r"^\.[a-z0-9]+(\.[a-z0-9]+)?$")


def _suffix_literals(tree: ast.AST):
    """(line, suffixes) of each tuple / list / set / dict literal naming file endings."""
    for node in ast.walk(tree):
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            elts = node.elts
        elif isinstance(node, ast.Dict):
            elts = [k for k in node.keys if k is not None]
        else:
            continue
        found = [e.value for e in elts if isinstance(e, ast.Constant)
                 and isinstance(e.value, str) and SUFFIX.match(e.value)]
        if found:
            yield node, found


def _tables(tree: ast.AST) -> list[tuple[int, list[str]]]:
    """The suffix tables of a module: a collection bound to a name at module or class level
    holding two or more endings, or any literal of three or more (a reader telling apart
    two rows it reads, ``suf in (".tif", ".tiff")``, is not one)."""
    bodies = [tree.body] + [c.body for c in tree.body if isinstance(c, ast.ClassDef)]
    top = {id(n.value) for body in bodies for n in body
           if isinstance(n, (ast.Assign, ast.AnnAssign)) and n.value is not None}
    return [(node.lineno, found) for node, found in _suffix_literals(tree)
            if len(found) >= 3 or (len(found) >= 2 and id(node) in top)]


def test_no_other_table_of_file_suffixes():
    """Outside io/formats.py no module holds a table of file endings (``_tables``)."""
    tables = []
    for path in sorted(PACKAGE.rglob("*.py")):
        if path == Path(formats.__file__).resolve():
            continue
        for line, found in _tables(ast.parse(path.read_text(encoding="utf-8"))):
            tables.append(f"{path.relative_to(PACKAGE.parent)}:{line}: {found}")
    assert not tables, "suffix tables outside surfels/io/formats.py:\n" + "\n".join(tables)


def test_the_scan_finds_a_table():
    """The scan above sees the shapes of table it forbids, and lets a reader's test pass."""
    src = ('A = (".obj", ".stl")\nclass K:\n    B = {".png": 1, ".gif": 2}\ndef f(s):\n'
           '    C = [".x", ".y"]\n    return s in (".nii", ".npy", ".tif"), s in (".tif", ".tiff")\n')
    assert [line for line, _ in _tables(ast.parse(src))] == [1, 3, 6]


def test_the_table_is_well_formed():
    names = [f.suffix for f in FORMATS]
    assert len(names) == len(set(names))
    for f in FORMATS:
        assert SUFFIX.match(f.suffix) and f.description
        assert f.reads or f.writes
        assert set(f.reads) | set(f.writes) <= set(KINDS)
    with pytest.raises(ValueError, match="unknown kind"):
        suffixes(reads="meshes")


def test_every_reader_and_writer_takes_its_endings_from_the_table():
    from surfels.io.meshes import MESH_SUFFIXES, POINT_SUFFIXES
    from surfels.io.volumes import VOLUME_SUFFIXES
    from surfels.mesh.types import MESH_FORMATS
    from surfels.render import animate
    from surfels.script.handlers import mesh as mesh_commands

    by_kind = {k: {f.suffix for f in FORMATS if k in f.reads} for k in KINDS}
    assert set(MESH_SUFFIXES) == by_kind["mesh"]
    assert set(POINT_SUFFIXES) == by_kind["points"]
    assert set(VOLUME_SUFFIXES) == by_kind["volume"]
    assert set(MESH_FORMATS) == {f.suffix for f in FORMATS if "mesh" in f.writes}
    assert set(animate.MESH_SUFFIXES) == by_kind["mesh"] - {".ply"}
    assert set(animate.FORMATS) == {f.suffix for f in FORMATS
                                    if {"image", "animation"} & set(f.writes)}
    assert set(mesh_commands.MESH_SUFFIXES) == set(MESH_FORMATS) - {".ply"}


def test_load_and_save_know_exactly_the_table_s_particle_mesh_and_point_files():
    from surfels import session
    from surfels.script.commands import load_registrars

    load_registrars()
    readable = {f.suffix for f in FORMATS if {"particles", "mesh", "points"} & set(f.reads)}
    writable = {f.suffix for f in FORMATS if {"particles", "mesh"} & set(f.writes)}
    assert set(session.LOADERS) == readable
    assert set(session.SAVERS) == writable


def test_load_of_a_volume_names_volume(tmp_path):
    from surfels import Session
    from surfels.errors import ScriptError

    s = Session()
    s.base_dir = tmp_path
    (tmp_path / "head.nii.gz").write_bytes(b"")
    with pytest.raises(ScriptError, match=r'head.nii.gz: LOAD reads particle files.*VOLUME "head'):
        s.execute('LOAD "head.nii.gz"')


@pytest.mark.parametrize("name, suffix", [("a.PLY", ".ply"), ("b.nii.gz", ".nii.gz"),
                                          ("c.tar.gz", ".gz"), ("noext", "")])
def test_suffix_of(name, suffix):
    assert suffix_of(Path("x") / name) == suffix
