"""Property tests: the only failure on any input is a surfels ScriptError, and a failing
command leaves the session exactly as it was."""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import surfels
from surfels.errors import ScriptError
from surfels.script import parse
from surfels.script.parser import _grammar
from surfels.session import Session

KEYWORDS = sorted(_grammar()[1].values())
NUMBERS = ["0", "1", "2", "3", "4", "-1", "0.5", "2.5", ".25", "-0.75", "1e9", "1e-9",
           "7", "1.5e1", "+2", "10"]
STRINGS = ['"a.ply"', '"out.ply"', '"inc.surf"', '"bad.surf"', '"self.surf"', '"nope.ply"',
           '"x.obj"', '"x.xyz"', '"sub/"']
PUNCT = ["=", "s=", "s", "SIZE", "#", "\n", "'", '"', "(", ";"]



_A_PLY: list[bytes] = []


def _make_dir(d: Path) -> Path:
    if not _A_PLY:
        surfels.save(surfels.sphere(2.0, 1.0), d / "a.ply")
        _A_PLY.append((d / "a.ply").read_bytes())
    (d / "a.ply").write_bytes(_A_PLY[0])
    (d / "inc.surf").write_text("DEFAULT s=1\nFOCUS 2\nMAKE_SPHERE s=1 RADIUS_EQUAL 2\n")
    (d / "bad.surf").write_text("DEFAULT s=1\nFOCUS 3\nLOAD \"nope.ply\"\n")
    (d / "self.surf").write_text("DEFAULT s=1\nSCRIPT \"self.surf\"\n")
    return d


_DIR = _make_dir(Path(tempfile.mkdtemp(prefix="surfels-props-")))


def _session(folder: Path = _DIR) -> Session:
    s = Session(stdout=io.StringIO())
    s.base_dir = folder
    s.max_particles = 3000
    return s


def _run_checked(s: Session, text: str) -> None:
    """Parse and run; every error must be a ScriptError that changed nothing."""
    try:
        commands = parse(text, "p.surf", _DIR)
    except ScriptError as exc:
        assert exc.file == "p.surf" and str(exc).startswith("p.surf:")
        return
    for cmd in commands:
        before = s.snapshot()
        try:
            s.execute(cmd)
        except ScriptError as exc:
            assert s.snapshot() == before, f"{cmd.text!r} failed ({exc}) and changed the session"
            assert exc.line is not None
        if s.quit_requested:
            break


FAST = settings(max_examples=60, deadline=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@FAST
@given(st.text(max_size=200))
def test_random_text_only_fails_with_script_error(text):
    try:
        parse(text, "p.surf", _DIR)
    except ScriptError as exc:
        assert str(exc).startswith("p.surf:")


token = st.sampled_from(KEYWORDS + NUMBERS + STRINGS + PUNCT)


@FAST
@given(st.lists(st.lists(token, min_size=1, max_size=9), min_size=1, max_size=6))
def test_random_token_sequences(unbuilt, lines):
    _run_checked(_session(), "\n".join(" ".join(line) for line in lines))


num = st.sampled_from(NUMBERS)
vec = st.tuples(num, num, num).map(" ".join)
size = st.tuples(st.sampled_from(["s=", "s =", "SIZE = ", "s= "]), num).map("".join)
fname = st.sampled_from(STRINGS)
onoff = st.sampled_from(["MOPS_ON", "MOPS_OFF", "ON"])
COMMAND = st.one_of(
    st.builds("ANIMATE {}".format, st.sampled_from(["0", "1", "2", "3", "-1", "2.5"])),
    st.just("CAMERA RESET"), st.just("COMPUTE CORRESPONDENCE"),
    st.builds("CORRESPOND {}".format, st.sampled_from(["MOPS_OFF", "MOPS_MACRO", "MOPS_MICRO",
                                                        "MOPS_BOTH"])),
    st.builds("CORRESPOND PARAMETERS MOPS_MACRO {}".format,
              st.sampled_from(["EIGEN", "RIGID", "0", "1", "2"])),
    st.builds("CORRESPOND TARGET {}".format, num),
    st.builds("CORRESPOND SEED {} {}".format, num, num),
    st.builds("DEFAULT {}".format, size),
    st.builds("DYNAMICS {}".format, onoff),
    st.builds("FOCUS {}".format, num),
    st.builds("HIGHLIGHT {} {}".format, vec, size),
    st.sampled_from(["HIGHLIGHT ALL", "HIGHLIGHT NONE", "PARTICLE NUMBER", "PARTICLE DELETE",
                     "STOP", "GO", "UI", "QUIT"]),
    st.builds("INTERPOLATION {} {}".format, st.sampled_from(["GROW", "STRETCH"]), onoff),
    st.builds("LOAD {}".format, fname), st.builds("SAVE {}".format, fname),
    st.builds("SCRIPT {}".format, fname), st.builds("VISUALIZE {}".format, fname),
    st.builds("MAKE_TORUS {} {} {}".format, num, num, size),
    st.builds("MAKE_TORUS {} {} {} {}".format, num, num, vec, size),
    st.builds("MAKE_SPHERE {} RADIUS_EQUAL {}".format, size, num),
    st.builds("MAKE_SPHERE {} {} RADIUS_EQUAL {}".format, vec, size, num),
    st.builds("MORPH {}".format, num), st.builds("MORPH {} {}".format, fname, num),
    st.builds("PARTICLE {} {}".format, vec, size),
    st.builds("PARTICLE {} {} {}".format, vec, vec, size),
    st.builds("ROTATE AXIS {} ANGLE {}".format, vec, num),
    st.builds("ROTATE AXIS {} ANGLE {} CENTER {}".format, vec, num, vec),
    st.builds("VOLUME {} {} {} {} {}".format, fname, size, num, num, num),
    st.builds("PHYSICS {} = {}".format, st.sampled_from(["damping", "dt", "c_p", "cutoff",
                                                         "sigma", "bogus"]), num),
)


@FAST
@given(st.lists(COMMAND, min_size=1, max_size=8))
def test_random_command_sequences_fail_cleanly(unbuilt, lines):
    _run_checked(_session(), "\n".join(lines))


@FAST
@given(st.lists(COMMAND, min_size=1, max_size=8))
def test_history_replays_to_the_same_state(unbuilt, lines):
    """A session's history (what the UI saves as a script) rebuilds exactly its state."""
    with tempfile.TemporaryDirectory() as d:
        folder = _make_dir(Path(d))
        s = _session(folder)
        for line in lines:
            try:
                s.execute(line)
            except ScriptError:
                pass
            if s.quit_requested:
                break
        folder = _make_dir(Path(d))  # the files as they were when s started
        for extra in set(folder.iterdir()) - {folder / n for n in
                                              ("a.ply", "inc.surf", "bad.surf", "self.surf")}:
            extra.unlink()
        replay = _session(folder)
        replay.run_string("\n".join(s.history))
    assert replay.history == s.history
    replay.quit_requested = s.quit_requested  # QUIT itself is not recorded
    assert replay.snapshot() == s.snapshot()


@pytest.mark.parametrize("text", ["FOCUS 2\nDEFAULT s=1", "SCRIPT \"inc.surf\""])
def test_failures_after_success_keep_earlier_state(unbuilt, text, tmp_path):
    s = _session(_make_dir(tmp_path))
    s.run_string(text)
    snap = s.snapshot()
    for bad in ["MORPH 3", "LOAD \"nope.ply\"", "SCRIPT \"bad.surf\"", "SCRIPT \"self.surf\"",
                "MAKE_TORUS 1 2 s=1", "MAKE_SPHERE s=0.01 RADIUS_EQUAL 100", "SAVE \"x.xyz\"",
                "CORRESPOND TARGET 9", "PHYSICS dt = 5", "ROTATE AXIS 0 0 1 ANGLE 1e999"]:
        with pytest.raises(ScriptError):
            s.run_string(bad)
        assert s.snapshot() == snap, bad
