"""The package's import structure (README "Architecture"): dependencies point one way and
files import each other without circles.

Rules, read from the source with ``ast`` (no module is imported):

- **Layers.** ``APP`` is the application layer (the script language, the session, the
  CLI, the web UI, batch runs). No module outside it imports it, at any level: an import
  inside a function is a dependency too. The one exception is a deprecation shim listed
  in ``DEPRECATED`` (it imports only when the deprecated name is used).
- **Circles.** The graph of every import between files has no cycle: module-level
  imports and those inside functions alike (a function-level import is a dependency
  that runs later, and a circle through it is a circle). ``if TYPE_CHECKING:`` blocks
  do not count: they never run.
- **Batch below the CLI.** The batch runs CLI commands on the ``CommandLine`` the CLI
  hands in: no ``surfels.batch`` module but the package's ``run_batch`` (which binds the
  surfels CLI) imports a ``surfels.cli`` module.

An import of a package counts as an import of its ``__init__``; ``from pkg import name``
counts as an import of ``pkg.name`` when that is a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "surfels"
APP = ("surfels.script", "surfels.session", "surfels.cli", "surfels.ui", "surfels.batch")
DEPRECATED = {("surfels.render", "surfels.script.handlers.render")}
"""(library module, application module): a lazy import behind a deprecated name
(``surfels.render.render_command``, README "Architecture")."""


def _modules() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = list(path.relative_to(ROOT).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[str, int, bool]]:
    """[(imported surfels module, line, at module level)] of one file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: list[tuple[str, int, bool]] = []

    def target(module: str | None, level: int) -> str:
        if not level:
            return module or ""
        base = package[:len(package) - (level - 1)]
        return ".".join(base + ([module] if module else []))

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue  # annotations only, never run
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                visit(child, False)
            elif isinstance(child, ast.Import):
                found.extend((a.name, child.lineno, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = target(child.module, child.level)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    found.append((sub if sub in MODULES else base, child.lineno, top))
            else:
                visit(child, top)

    visit(tree, True)
    return [(m, line, top) for m, line, top in found if m in MODULES and m != name]


IMPORTS = {name: _imports(name, path) for name, path in MODULES.items()}


def _in_app(module: str) -> bool:
    return any(module == a or module.startswith(a + ".") for a in APP)


def _cycles(graph: dict[str, set[str]] | None = None) -> list[frozenset[str]]:
    """The strongly connected sets (more than one module) of an import graph (default:
    every import of the package, at any level)."""
    if graph is None:
        graph = {n: {m for m, _, _ in imps} for n, imps in IMPORTS.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[frozenset[str]] = []

    def strong(v: str) -> None:  # Tarjan's algorithm
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return out


def test_the_reader_sees_the_imports_it_must():
    """The checks below are only as good as the import reader: it finds a module-level,
    a relative, a function-level and a TYPE_CHECKING import where they are."""
    session = {(m, top) for m, _, top in IMPORTS["surfels.session"]}
    assert ("surfels.script.commands", True) in session    # from .script.commands import ...
    assert ("surfels.physics.simulation", True) in session
    commands = {m for m, _, _ in IMPORTS["surfels.script.commands"]}
    assert "surfels.session" not in commands                # only under TYPE_CHECKING
    parser = {(m, top) for m, _, top in IMPORTS["surfels.script.parser"]}
    assert ("surfels.io.paths", False) in parser            # inside parse_file
    assert ("surfels.io.paths", True) not in parser


def test_no_library_module_imports_the_application_layer():
    bad = [f"{name} line {line} imports {module}"
           for name, imps in sorted(IMPORTS.items()) if name != "surfels" and not _in_app(name)
           for module, line, _ in imps
           if _in_app(module) and (name, module) not in DEPRECATED]
    assert not bad, "library -> application imports:\n" + "\n".join(bad)


def test_the_deprecated_render_command_still_works():
    import surfels.render
    from surfels.script.handlers.render import render_command

    with pytest.warns(DeprecationWarning, match="surfels.script.handlers.render"):
        assert surfels.render.render_command is render_command


def test_no_import_circle_between_files():
    """No cycle at all, function-level imports included."""
    cycles = _cycles()
    assert not cycles, "import circles: " + "; ".join(" <-> ".join(sorted(c)) for c in cycles)


def test_the_circle_search_finds_a_circle_through_a_function_level_import():
    """The search is only as good as its graph: a function-level edge closing a loop (as
    batch.jobs -> cli -> cli.batch -> batch -> batch.runner -> batch.jobs did) is found."""
    graph = {n: {m for m, _, _ in imps} for n, imps in IMPORTS.items()}
    graph["surfels.errors"] = graph["surfels.errors"] | {"surfels.cli"}  # a planted loop
    (found,) = [c for c in _cycles(graph) if "surfels.errors" in c]
    assert {"surfels.errors", "surfels.cli", "surfels.cli.main"} <= found


def test_the_batch_imports_the_cli_only_to_bind_it():
    bad = [f"{name} line {line} imports {module}"
           for name, imps in sorted(IMPORTS.items())
           if name.startswith("surfels.batch.")
           for module, line, _ in imps if module == "surfels.cli" or
           module.startswith("surfels.cli.")]
    assert not bad, "batch -> cli imports:\n" + "\n".join(bad)
    assert ("surfels.cli.batch", False) in {(m, top) for m, _, top in IMPORTS["surfels.batch"]}


def _contract() -> dict:
    tomllib = pytest.importorskip("tomllib")  # Python >= 3.11
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]
    (contract,) = config["contracts"]
    return contract


def test_the_import_linter_contract_names_every_library_module():
    contract = _contract()
    top = {".".join(name.split(".")[:2]) for name in MODULES if name != "surfels"}
    assert set(contract["source_modules"]) == {m for m in top if not _in_app(m)}
    assert set(contract["forbidden_modules"]) == set(APP)
    assert {tuple(i.split(" -> ")) for i in contract["ignore_imports"]} == DEPRECATED


def test_the_import_linter_contract_is_kept(capsys):
    """The same layer rule through import-linter (``lint-imports``, pyproject.toml)."""
    cli = pytest.importorskip("importlinter.cli")
    code = cli.lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True)
    assert code == 0, capsys.readouterr().out
