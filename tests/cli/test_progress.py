"""The command progress bars show the displacement limiter's count when it is not zero."""

import io
import os
import subprocess
import sys
import time

from rich.console import Console

from surfels.cli.progress import command_bars


def _render(counts):
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=160)
    held = iter(counts)
    factory = command_bars(console, limited=lambda: next(held))
    with factory("ANIMATE", 10) as bar:
        for done in range(1, len(counts)):
            bar.update(done)
            time.sleep(0.15)  # let the bar redraw
    return out.getvalue()


def test_the_bar_shows_the_particle_steps_a_command_added():
    text = _render([7, 7, 12, 19])  # 7 from earlier commands, then 5 and 12 in this one
    assert "limiter: 12 particle-steps held back" in text
    assert "limiter: 19" not in text and "limiter: 7 " not in text


def test_no_note_while_the_limiter_is_idle():
    assert "limiter" not in _render([3, 3, 3])


def test_animate_of_a_squeezed_pair_reports_the_limiter(tmp_path):
    # a pair at 0.5 r(1,1): the limiter holds both particles back in the first steps
    (tmp_path / "p.surf").write_text("PARTICLE 0 0 0 s=1\nPARTICLE 0.866 0 0 s=1\nANIMATE 40\n")
    env = dict(os.environ, COLUMNS="160", FORCE_COLOR="1", TTY_COMPATIBLE="1", TTY_INTERACTIVE="1")
    p = subprocess.run([sys.executable, "-c", "from surfels.cli import app; app()", "run", "p.surf"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stderr
    assert "limiter:" in p.stderr and "particle-steps held back" in p.stderr
    (tmp_path / "q.surf").write_text("PARTICLE 0 0 0 s=1\nPARTICLE 1.9 0 0 s=1\nANIMATE 40\n")
    q = subprocess.run([sys.executable, "-c", "from surfels.cli import app; app()", "run", "q.surf"],
                       cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert q.returncode == 0 and "ANIMATE" in q.stderr and "limiter" not in q.stderr
