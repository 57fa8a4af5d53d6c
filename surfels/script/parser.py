"""Parse scripts of the Appendix A language (grammar.lark) into ``Command`` objects.

``parse(text, file, base_dir)`` turns a whole script into a list of Commands or raises
``ScriptError`` with ``FILE:LINE:COL: message`` naming the offending text and what was
expected. Numbers are checked here (whole numbers where the command counts, sizes
> 0, ...) so a script with a typo on line 50 fails before line 1 runs.
"""

from __future__ import annotations

import difflib
import math
import re
import threading
from functools import lru_cache
from pathlib import Path
from typing import Any

from ..errors import ScriptError
from .command import Command, _command  # noqa: F401 (Command is re-exported)

_GRAMMAR_FILE = Path(__file__).with_name("grammar.lark")
_KEYWORD_RE = re.compile(r'^([A-Z_]+): "([a-z_]+)"i$', re.M)


# ------------------------------------------------------------------ the parser
@lru_cache(maxsize=1)
def _grammar() -> tuple[str, dict[str, str]]:
    text = _GRAMMAR_FILE.read_text()
    keywords = dict(_KEYWORD_RE.findall(text))
    text += "\n_keyword: " + " | ".join(keywords) + "\n"
    return text, {k: v.upper() for k, v in keywords.items()}


@lru_cache(maxsize=1)
def _lark():
    from lark import Lark

    return Lark(_grammar()[0], parser="lalr", lexer="contextual", propagate_positions=True,
                maybe_placeholders=False)


@lru_cache(maxsize=1)
def builtin_command_words() -> tuple[str, ...]:
    """The keywords that start a built-in command (ANIMATE, CAMERA, ...), sorted."""
    accepts = _lark().parse_interactive("").accepts()
    kw = _grammar()[1]
    return tuple(sorted(kw[t] for t in accepts if t in kw))


def _describe(terminal: str) -> str:
    kw = _grammar()[1]
    if terminal in ("S", "SIZE"):
        return f"{kw[terminal].lower() if terminal == 'S' else kw[terminal]}="
    if terminal in kw:
        return kw[terminal]
    return {"NUM": "a number", "STRING": 'a "double-quoted" file name', "WORD": "a word",
            "EQUAL": "'='", "_NL": "end of line", "$END": "end of line"}.get(terminal, terminal)


def _expected(names) -> str:
    descr = sorted({_describe(n) for n in names})
    if "end of line" in descr:  # list it last
        descr.remove("end of line")
        descr.append("end of line")
    if not descr:
        return "nothing more"
    if len(descr) == 1:
        return descr[0]
    return ", ".join(descr[:-1]) + " or " + descr[-1]


def _first_word(line_text: str) -> tuple[str, int]:
    m = re.match(r"\s*([^\s#]+)", line_text)
    if not m:
        return "", 1
    return m.group(1), m.start(1) + 1


def known_command_words() -> list[str]:
    """Built-in command keywords plus the extension words registered in commands.py."""
    from .commands import extension_words

    return sorted(set(builtin_command_words()) | set(extension_words()))


def _unknown_command(word: str, file: str, line: int, col: int) -> ScriptError:
    known = known_command_words()
    close = difflib.get_close_matches(word.upper(), known, n=1, cutoff=0.6)
    hint = f" (did you mean {close[0]}?)" if close else ""
    return ScriptError(f"unknown command {word!r}{hint}; expected one of {', '.join(known)}",
                       file, line, col)


def parse(text: str, file: str = "<string>", base_dir: Path | str | None = None) -> list[Command]:
    """Parse a whole script.

    Args:
        text: the script's text.
        file: name shown in error messages (the script's path).
        base_dir: folder that relative file names resolve against (default: the
            folder of ``file`` if it is a path, else the current folder).

    Returns:
        The commands in order.

    Raises:
        ScriptError: the first syntax or argument error, located as FILE:LINE:COL.
    """
    from lark.exceptions import UnexpectedCharacters, UnexpectedInput, UnexpectedToken

    if not isinstance(text, str):
        raise ScriptError(f"script text must be a string, got {type(text).__name__}", file)
    if base_dir is None:
        base_dir = Path(file).parent if file and not file.startswith("<") else Path.cwd()
    base_dir = Path(base_dir)
    if text.startswith("\ufeff"):  # a UTF-8 byte-order mark (Windows editors write one)
        text = text[1:]
    if "\x00" in text:
        ln = text[: text.index("\x00")].count("\n") + 1
        raise ScriptError("the script holds a NUL character (is it a binary file?)", file, ln)
    fast = _parse_by_lines(text, file, base_dir)
    if fast is not None:
        return fast
    lines = text.splitlines()
    try:
        tree = _lark().parse(text + "\n")
    except UnexpectedInput as exc:
        ln, col = exc.line, exc.column
        if ln is None or ln < 1:  # the end of input: point just after the last text
            ln = max(1, len(lines))
            col = len(lines[-1]) + 1 if lines else 1
        line_text = lines[ln - 1] if 0 < ln <= len(lines) else ""
        word, wcol = _first_word(line_text)
        if word and word.upper() not in known_command_words() and wcol <= col:
            raise _unknown_command(word, file, ln, wcol) from None
        try:
            accepts = exc.interactive_parser.accepts() if exc.interactive_parser else set()
        except Exception:  # pragma: no cover - lark could not replay the state
            accepts = set()
        if isinstance(exc, UnexpectedToken):
            accepts = accepts or set(exc.expected)
            tok = exc.token
            what = ("end of line" if tok.type in ("_NL", "$END")
                    else repr(str(tok)))
        else:
            assert isinstance(exc, UnexpectedCharacters)
            accepts = accepts or set(exc.allowed or ())
            m = re.match(r"\S+", line_text[col - 1:]) if line_text else None
            what = repr(m.group(0)) if m else repr(line_text[col - 1:col])
        accepts.discard("COMMENT")
        cmd = word.upper() if word else ""
        ctx = f"{cmd}: " if cmd in builtin_command_words() else ""
        bare = _unquoted_file(line_text)
        if bare is not None:   # RENDER x.png: lark's list of 60 tokens said nothing useful
            raise ScriptError(f'{ctx}unexpected {what}; a file name is a double-quoted '
                              f'string: {word} "{bare}"', file, ln, col) from None
        raise ScriptError(f"{ctx}unexpected {what}; expected {_expected(accepts)}",
                          file, ln, col) from None
    return [_Builder(text, file, base_dir).command(st) for st in tree.children]


def _unquoted_file(line: str) -> str | None:
    """A file name written without its double quotes on ``line`` (a word ending in one of
    the endings surfels reads or writes), or None."""
    from ..io.formats import FORMATS

    outside = re.sub(r'"[^"]*"', " ", line.split("#", 1)[0])
    endings = "|".join(re.escape(f.suffix) for f in sorted(FORMATS, key=lambda f: -len(f.suffix)))
    m = re.search(rf"(?<![\w\"])([\w./~-]*\w(?:{endings}))(?![\w.])", outside, re.IGNORECASE)
    return m.group(1) if m else None


# ---------------------------------------------------------- the line cache
# Lark costs ~0.3 ms a line, 60 s for a 200k-line script. Every statement is one line, and
# the tree of a line depends only on its sequence of tokens with numbers and strings
# abstracted (identifiers by their lower-case text, which is what decides how lark lexes
# them). So each line is tokenized here, the first line of each shape is parsed by lark
# alone, and later lines of that shape reuse its tree with their own token values and
# positions. Anything the tokenizer does not know, and every line lark refuses, sends the
# whole script through the full parse above, so errors are found and worded as before.
_NUMBER = r'[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?'
_TOKEN = re.compile(r'[ \t\f\r]+|#[^\n]*'  # white space and comments: unnamed, dropped
                    rf'|(?P<num>{_NUMBER}(?![A-Za-z_0-9.]))'
                    r'|(?P<word>[A-Za-z_][A-Za-z0-9_]*)|(?P<string>"[^"\n]*")|(?P<eq>=)|(?P<bad>.)')
_TEMPLATES: dict[tuple, tuple] = {}
_MAX_TEMPLATES = 4096
_TEMPLATE_LOCK = threading.Lock()


_PLAIN = re.compile(r"[ -!$-~]*")  # printable ASCII and spaces, no '"' (strings) or '#' (comments)
_NUM = re.compile(_NUMBER)
_WORD = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _tokens(line: str):
    """[(kind, text, column from 0)] of one line, or None if it holds an unknown character.

    A line of space-separated words and numbers (the common case) is cut at its spaces
    and each piece matched whole (a number or a word; anything else, such as ``s=1``,
    through ``_TOKEN``); this is what ``_TOKEN`` makes of the whole line, since a space
    ends every token, at several times its speed."""
    if not _PLAIN.fullmatch(line):
        return _regex_tokens(line)
    out = []
    col = 0
    for piece in line.split(" "):
        if piece:
            if _NUM.fullmatch(piece):
                out.append(("num", piece, col))
            elif _WORD.fullmatch(piece):
                out.append(("word", piece, col))
            else:
                sub = _regex_tokens(piece)
                if sub is None:
                    return None
                out.extend((kind, text, col + at) for kind, text, at in sub)
        col += len(piece) + 1
    return out


def _regex_tokens(line: str):
    """``_tokens`` through ``_TOKEN`` alone."""
    out = [(m.lastgroup, m.group(), m.start()) for m in _TOKEN.finditer(line) if m.lastgroup]
    if out and any(t[0] == "bad" for t in out):
        return None
    return out


def _template(line: str, toks, key):
    """The template of a line shape, parsed by lark from its first line, or None: (the
    statement tree, {start column: token index}, its leaves as (children list, position,
    template token), its subtrees children first)."""
    from lark import Token
    from lark.exceptions import UnexpectedInput

    entry = _TEMPLATES.get(key)
    if entry is None:
        try:
            tree = _lark().parse(line + "\n")
        except UnexpectedInput:
            return None
        if len(tree.children) != 1:
            return None
        st = tree.children[0]
        leaves, trees = [], []

        def walk(node):
            for i, c in enumerate(node.children):
                if isinstance(c, Token):
                    leaves.append((node.children, i, c))
                else:
                    walk(c)
            trees.append(node)

        walk(st)
        if len(_TEMPLATES) >= _MAX_TEMPLATES:
            _TEMPLATES.clear()
        index = {t[2]: i for i, t in enumerate(toks)}
        slots = [(children, i, index[tt.start_pos], tt.type) for children, i, tt in leaves]
        entry = _TEMPLATES[key] = (st, index, leaves, trees, slots)
    return entry


def _quick(entry, toks, line: int, offset: int, Token):
    """``_instantiate`` without the positions only an error message reads: the leaves get
    their values, lines and columns, file names their offsets too, the statement its
    span; the subtrees keep stale spans (a ScriptError built from this tree is redone
    through ``_instantiate``)."""
    st, slots = entry[0], entry[4]
    for children, i, k, kind in slots:
        _, value, col = toks[k]
        tok = str.__new__(Token, value)
        tok.type, tok.value, tok.line, tok.column = kind, value, line, col + 1
        if kind == "STRING":
            tok.start_pos = offset + col
            tok.end_pos = tok.start_pos + len(value)
        children[i] = tok
    first, last = slots[0][2], slots[-1][2]
    a, b = toks[first][2], toks[last][2] + len(toks[last][1])
    m = st.meta
    m.line = m.end_line = line
    m.column, m.end_column = a + 1, b + 1
    m.start_pos, m.end_pos = offset + a, offset + b
    return st


def _instantiate(entry, toks, line: int, offset: int, Token):
    """The template's tree, in place, with the tokens and positions of another line."""
    st, index, leaves, trees = entry[:4]
    for children, i, tt in leaves:
        _, value, col = toks[index[tt.start_pos]]
        tok = str.__new__(Token, value)  # lark's Token, without its costly constructor
        tok.type, tok.value = tt.type, value
        tok.start_pos = offset + col
        tok.line = tok.end_line = line
        tok.column = col + 1
        tok.end_column = col + 1 + len(value)
        tok.end_pos = tok.start_pos + len(value)
        children[i] = tok
    for tree in trees:  # children first: each span runs from its first to its last leaf
        first, last = tree.children[0], tree.children[-1]
        first = first if isinstance(first, Token) else first.meta
        last = last if isinstance(last, Token) else last.meta
        m = tree.meta
        m.line, m.column, m.start_pos = first.line, first.column, first.start_pos
        m.end_line, m.end_column, m.end_pos = last.end_line, last.end_column, last.end_pos
    return st


def _parse_by_lines(text: str, file: str, base_dir: Path) -> list[Command] | None:
    """``parse`` through the line cache; None when the full parse must decide."""
    with _TEMPLATE_LOCK:  # templates are filled in place
        return _by_lines(text, file, base_dir)


def _by_lines(text: str, file: str, base_dir: Path) -> list[Command] | None:
    from lark import Token

    builder = _Builder(text, file, base_dir)
    commands = []
    first_error = None
    offset = 0
    same: dict[str, Command] = {}  # a line repeated verbatim builds the same Command
    for number, line in enumerate(text.split("\n"), 1):
        start, offset = offset, offset + len(line) + 1
        seen = same.get(line)
        if seen is not None:
            if first_error is None:  # dataclasses.replace costs 10x more
                commands.append(_command(seen.name, seen.args, seen.text, seen.file, number,
                                         seen.column, seen.base_dir, seen.file_span))
            continue
        toks = _tokens(line)
        if toks is None:
            return None
        if not toks:
            continue
        key = tuple(t[1].lower() if t[0] == "word" else t[0] for t in toks)
        entry = _template(line, toks, key)
        if entry is None:
            return None
        if first_error is not None:
            continue  # a later syntax error would be reported first: keep checking
        try:
            cmd = builder.command(_quick(entry, toks, number, start, Token))
        except ScriptError:
            try:  # again with every position, which the message names
                cmd = builder.command(_instantiate(entry, toks, number, start, Token))
            except ScriptError as exc:
                first_error = exc
                continue
        commands.append(cmd)
        same[line] = cmd
    if first_error is not None:
        raise first_error
    return commands


def parse_file(path: Path | str, display: str | None = None) -> list[Command]:
    """Read and parse a script file; relative names in it resolve against its folder."""
    from ..errors import FileFormatError
    from ..io.paths import regular_file

    path = Path(path)
    shown = display or str(path)
    try:
        regular_file(path, "script")
    except FileFormatError as exc:
        why = str(exc).split(": ", 1)[1]
        raise ScriptError("no such script file" if why == "no such file" else why, shown) from None
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ScriptError(f"not a text file ({exc.reason} at byte {exc.start})", shown) from None
    except OSError as exc:
        raise ScriptError(f"cannot read the script: {exc.strerror}", shown) from None
    return parse(text, shown, path.parent)


def _check(cmd: Command) -> None:
    """Run the parse-time check registered for an extension command (``register_command(...,
    check=)``): a check validates the arguments without a session, so a misspelled option on
    line 50 stops the script before line 1 runs. A surfels error it raises is located at
    the command."""
    from ..errors import SurfelsError
    from .commands import check_for

    check = check_for(cmd.name)
    if check is None:
        return
    try:
        check(cmd)
    except ScriptError:
        raise
    except SurfelsError as exc:
        raise cmd.error(f"{cmd.name}: {exc}") from None


# -------------------------------------------------------- tree -> Command
class _Builder:
    """Turns one statement tree into a Command, validating its numbers."""

    def __init__(self, text: str, file: str, base_dir: Path):
        self.text = text
        self.file = file
        self.base_dir = base_dir

    # ---- leaves
    def _err(self, node, message: str) -> ScriptError:
        from lark import Token

        if isinstance(node, Token):
            return ScriptError(message, self.file, node.line, node.column)
        return ScriptError(message, self.file, node.meta.line, node.meta.column)

    def _tok(self, tree):
        return tree.children[0]

    def num(self, tree, what: str) -> float:
        tok = self._tok(tree)
        value = float(tok)
        if not math.isfinite(value):
            raise self._err(tok, f"{what}: {str(tok)!r} is out of range")
        return value

    def integer(self, tree, what: str, minimum: int | None = None) -> int:
        tok = self._tok(tree)
        if not re.fullmatch(r"[+-]?\d+", str(tok)):
            raise self._err(tok, f"{what} must be a whole number, got {str(tok)!r}")
        if len(str(tok).lstrip("+-").lstrip("0")) > 18:
            raise self._err(tok, f"{what}: {str(tok)[:24]}... is out of range (at most 18 digits)")
        value = int(str(tok))
        if minimum is not None and value < minimum:
            raise self._err(tok, f"{what} must be >= {minimum}, got {value}")
        return value

    def vec3(self, tree, what: str) -> tuple[float, float, float]:
        return tuple(self.num(c, what) for c in tree.children)  # type: ignore[return-value]

    def size(self, tree, what: str = "particle size", positive: bool = True) -> float:
        value_tree = tree.children[-1]
        value = self.num(value_tree, what)
        if positive and value <= 0:
            raise self._err(self._tok(value_tree), f"{what} must be > 0, got {value:g}")
        if not positive and value < 0:
            raise self._err(self._tok(value_tree), f"{what} must be >= 0, got {value:g}")
        return value

    def string(self, tree) -> str:
        tok = self._tok(tree)
        value = str(tok)[1:-1]
        if not value.strip():
            raise self._err(tok, "empty file name")
        self._span = (tok.start_pos, tok.end_pos)
        return value

    @staticmethod
    def _sub(tree, name: str):
        return [c for c in tree.children if getattr(c, "data", None) == name]

    # ---- statements
    def command(self, st) -> Command:
        self._span = None
        kind = st.data
        method = getattr(self, f"_{kind}")
        name, args = method(st)
        start, end = st.meta.start_pos, st.meta.end_pos
        span = None
        if self._span is not None:
            span = (self._span[0] - start, self._span[1] - start)
        cmd = _command(name, args, self.text[start:end], self.file, st.meta.line,
                       st.meta.column, self.base_dir, span)
        if kind == "extension":
            _check(cmd)
        return cmd

    def _animate(self, st):
        return "ANIMATE", {"iterations": self.integer(st.children[1], "ANIMATE iterations", 0)}

    def _camera_reset(self, st):
        return "CAMERA RESET", {}

    def _compute_correspondence(self, st):
        return "COMPUTE CORRESPONDENCE", {}

    def _correspond_mode(self, st):
        return "CORRESPOND", {"mode": str(st.children[1].children[0]).upper()}

    def _correspond_parameters(self, st):
        sub = st.children[3].children[0]
        value = str(sub).upper()
        if sub.type == "NUM":
            if value not in ("0", "1"):
                raise self._err(sub, f"macro submode must be EIGEN (1) or RIGID (0), got {value!r}")
            value = "EIGEN" if value == "1" else "RIGID"
        return "CORRESPOND PARAMETERS", {"submode": value}

    def _correspond_eps(self, st):
        tree = st.children[2]
        value = self.num(tree, "CORRESPOND EPS")
        if not 0 < value <= 1:
            raise self._err(self._tok(tree), f"CORRESPOND EPS: the morph's eps must be in (0, 1] "
                                             f"(thesis default 0.03), got {value:g}")
        return "CORRESPOND EPS", {"epsilon": value}

    def _correspond_target(self, st):
        return "CORRESPOND TARGET", {"system": self.integer(st.children[2], "system number", 1)}

    def _correspond_seed(self, st):
        nums = self._sub(st, "num")
        vecs = self._sub(st, "vec3")
        for v in vecs:
            if not any(self.vec3(v, "sweep vector")):
                raise self._err(v, "sweep vector must not be 0 0 0")
        args = {"source": self.integer(nums[0], "source particle index", 0),
                "destination": self.integer(nums[1], "destination particle index", 0),
                "sweep_source": self.vec3(vecs[0], "sweep vector") if vecs else None,
                "sweep_destination": self.vec3(vecs[1], "sweep vector") if vecs else None}
        return "CORRESPOND SEED", args

    def _default(self, st):
        return "DEFAULT", {"size": self.size(st.children[1])}

    def _dynamics(self, st):
        return "DYNAMICS", {"on": str(st.children[1].children[0]).upper() == "MOPS_ON"}

    def _focus(self, st):
        return "FOCUS", {"system": self.integer(st.children[1], "system number", 1)}

    def _highlight(self, st):
        return "HIGHLIGHT", {"center": self.vec3(st.children[1], "HIGHLIGHT point"),
                             "radius": self.size(st.children[2], "HIGHLIGHT size", False)}

    def _highlight_all(self, st):
        return "HIGHLIGHT ALL", {}

    def _highlight_none(self, st):
        return "HIGHLIGHT NONE", {}

    def _interpolation(self, st):
        return "INTERPOLATION", {"heuristic": str(st.children[1].children[0]).upper(),
                                 "on": str(st.children[2].children[0]).upper() == "MOPS_ON"}

    def _load(self, st):
        return "LOAD", {"file": self.string(st.children[1])}

    def _make_torus(self, st):
        nums = self._sub(st, "num")
        vecs = self._sub(st, "vec3")
        major = self.num(nums[0], "torus major radius")
        minor = self.num(nums[1], "torus minor radius")
        for tree, v, what in ((nums[0], major, "major"), (nums[1], minor, "minor")):
            if v <= 0:
                raise self._err(self._tok(tree), f"torus {what} radius must be > 0, got {v:g}")
        return "MAKE_TORUS", {"major": major, "minor": minor,
                              "center": self.vec3(vecs[0], "torus center") if vecs else (0.0, 0.0, 0.0),
                              "size": self.size(self._sub(st, "size")[0])}

    def _make_sphere(self, st):
        vecs = self._sub(st, "vec3")
        rtree = self._sub(st, "num")[0]
        radius = self.num(rtree, "sphere radius")
        if radius <= 0:
            raise self._err(self._tok(rtree), f"sphere radius must be > 0, got {radius:g}")
        return "MAKE_SPHERE", {"center": self.vec3(vecs[0], "sphere center") if vecs else (0.0, 0.0, 0.0),
                               "size": self.size(self._sub(st, "size")[0]), "radius": radius}

    def _morph(self, st):
        strings = self._sub(st, "string")
        return "MORPH", {"file": self.string(strings[0]) if strings else None,
                         "iterations": self.integer(self._sub(st, "num")[0], "MORPH iterations", 1)}

    def _particle(self, st):
        vecs = self._sub(st, "vec3")
        normal = self.vec3(vecs[1], "particle normal") if len(vecs) > 1 else None
        if normal is not None and not any(normal):
            raise self._err(vecs[1], "particle normal must not be 0 0 0")
        return "PARTICLE", {"position": self.vec3(vecs[0], "particle position"), "normal": normal,
                            "size": self.size(self._sub(st, "size")[0])}

    def _particle_number(self, st):
        return "PARTICLE NUMBER", {}

    def _particle_delete(self, st):
        return "PARTICLE DELETE", {}

    def _stop(self, st):
        return "STOP", {}

    def _go(self, st):
        return "GO", {}

    def _quit(self, st):
        return "QUIT", {}

    def _rotate(self, st):
        vecs = self._sub(st, "vec3")
        axis = self.vec3(vecs[0], "rotation axis")
        if not any(axis):
            raise self._err(vecs[0], "rotation axis must not be 0 0 0")
        return "ROTATE", {"axis": axis, "angle": self.num(self._sub(st, "num")[0], "angle"),
                          "center": self.vec3(vecs[1], "rotation center") if len(vecs) > 1 else None}

    def _save(self, st):
        return "SAVE", {"file": self.string(st.children[1])}

    def _script(self, st):
        return "SCRIPT", {"file": self.string(st.children[1])}

    def _ui(self, st):
        return "UI", {}

    def _visualize(self, st):
        return "VISUALIZE", {"file": self.string(st.children[1])}

    def _volume(self, st):
        nums = self._sub(st, "num")
        kind = self.integer(nums[0], "VOLUME system type", 0)
        if kind not in (0, 1):
            raise self._err(self._tok(nums[0]),
                            f"VOLUME system type must be 0 (homogeneous) or 1 (heterogeneous), got {kind}")
        threshold = self.num(nums[1], "VOLUME threshold")
        if threshold < 0:
            raise self._err(self._tok(nums[1]), f"VOLUME threshold must be >= 0, got {threshold:g}")
        return "VOLUME", {"file": self.string(st.children[1]), "size": self.size(st.children[2]),
                          "heterogeneous": kind == 1, "threshold": threshold,
                          "iterations": self.integer(nums[2], "VOLUME iterations", 0)}

    def _physics(self, st):
        from ..params import Params

        names = set(Params.__dataclass_fields__)
        params: dict[str, float] = {}
        for opt in self._sub(st, "option"):
            wtok = opt.children[0].children[0]
            key = str(wtok).lower()
            if key not in names:
                close = difflib.get_close_matches(key, sorted(names), n=1)
                hint = f" (did you mean {close[0]}?)" if close else ""
                raise self._err(wtok, f"PHYSICS: unknown parameter {str(wtok)!r}{hint}; "
                                      f"known: {', '.join(sorted(names))}")
            params[key] = self.num(opt.children[-1], f"PHYSICS {key}")
        return "PHYSICS", {"params": params}

    def _extension(self, st):
        from .commands import extension_words

        wtok = st.children[0]
        name = str(wtok).upper()
        if name not in extension_words():
            raise _unknown_command(str(wtok), self.file, wtok.line, wtok.column)
        positional: list[Any] = []
        options: dict[str, Any] = {}
        for c in st.children[1:]:
            if c.data == "ext_option":
                key = str(c.children[0].children[0]).lower()
                options[key] = self._ext_value(c.children[-1])
            else:
                positional.append(self._ext_value(c))
        return name, {"positional": positional, "options": options}

    def _ext_value(self, tree):
        if tree.data == "num":
            tok = self._tok(tree)
            if re.fullmatch(r"[+-]?\d+", str(tok)):
                if len(str(tok).lstrip("+-").lstrip("0")) > 18:
                    raise self._err(tok, f"{str(tok)[:24]}... is out of range (at most 18 digits)")
                return int(str(tok))
            return self.num(tree, "number")
        if tree.data == "string":
            return str(self._tok(tree))[1:-1]
        return str(self._tok(tree))
