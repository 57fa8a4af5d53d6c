"""Issue 21's script reproducers, each as the issue wrote it, through ``surfels run``.

They run one after another in ONE child process (``_DRIVER``), each through the CLI's own
entry point (``surfels run CASE.surf -q``) with its stdout and stderr captured: a segfault
(the grid overflow of item 1) or a hang (items 2 and 10) kills or stalls the child, which
fails every case still to run instead of the test process, and the child's last "start"
line names the case. Each case reports its exit status, its lines and its CPU time.

The Python-API and other-command reproducers of the issue are tests next to the code they
exercise; the README's "Hardening" paragraph and issue 21 list where.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import surfels

CPU_BOUND_S = 30.0  # one case using more CPU than this is a hang (the fuzz suite's deadline)

# name -> (script text, expected exit status, text the one error line must hold)
CASES: dict[str, tuple[str, int, str]] = {
    # 1. segfaults: the int64 grid size overflowed
    "far particle, LOAD + ANIMATE": ('LOAD "far73.ply"\nANIMATE 1\n', 1, "coordinate limit"),
    "PARTICLE 1e308 + HIGHLIGHT ALL": ("PARTICLE 1e308 0 0 s=1e308\nHIGHLIGHT ALL\n", 1,
                                       "coordinate limit"),
    "PARTICLE 1e308 + HEAT": ("PARTICLE 1e308 0 0 s=1e308\nHEAT\n", 1, "coordinate limit"),
    "sizes 1e-38, ANIMATE": ('LOAD "tiny.ply"\nANIMATE 1\n', 1, "sizes must be"),
    # 2. hangs on size ratios
    "DEFAULT s=1 + s=1e-4, ANIMATE": ("DEFAULT s=1\nPARTICLE 0 0 0 s=1e-4\nANIMATE 1\n"
                                      "PARTICLE NUMBER\n", 0, ""),
    "DEFAULT s=1 + s=1e-5": ("DEFAULT s=1\nPARTICLE 0 0 0 s=1e-5\nANIMATE 1\n", 1,
                             "ratio of 1e+05"),
    "PUSH_SPHERE from 1e20": ("DEFAULT s=1\nPUSH_SPHERE 1e20 -1.56 3.49 RADIUS 1.33 TO 0 -1.3 1.35 "
                              "STEPS 4\n", 1, "coordinate limit"),
    # 3. silent NaN: nothing is saved
    "c_lj = 1e308": ('MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS c_lj = 1e308\nANIMATE 20\n'
                     'SAVE "x.ply"\n', 1, "c_lj = 1e+308"),
    "c_p = 1e308": ('MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS c_p = 1e308\nANIMATE 20\n'
                    'SAVE "x.ply"\n', 1, "c_p = 1e+308"),
    "lj_depth = 1e308": ('MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS lj_depth = 1e308\nANIMATE 20\n'
                         'SAVE "x.ply"\n', 1, "lj_depth = 1e+308"),
    "dt = 1": ('MAKE_SPHERE s=1 RADIUS_EQUAL 4\nPHYSICS dt = 1\nANIMATE 20\nSAVE "x.ply"\n', 1,
               "allowed (0, 0.1]"),
    # 5. memory blow-up
    "MESH of a link to /dev/zero": ('MESH "zero.ply"\n', 1, "character device"),
    # 6. internal errors
    "243 nested SCRIPTs": ('SCRIPT "nest0.surf"\n', 1, "deeper than 64"),
    "FOCUS with 5,000 digits": ("FOCUS " + "9" * 5000 + "\n", 1, "out of range"),
    "GROW_SPHERE TO -1e308": ("DEFAULT s=1\nGROW_SPHERE 0 0 3 RADIUS 2 TO -1e308 0 0 STEPS 3 s=1\n",
                              1, "coordinate limit"),
    "GROW_SPHERE s=1e-320": ("DEFAULT s=1\nGROW_SPHERE 0 0 3 RADIUS 2 TO 0 0 1 STEPS 3 s=1e-320\n",
                             1, "within"),
    "SAVE x.obj of an empty system": ('FOCUS 3\nSAVE "x.obj"\n', 1, "0 particle"),
    # 8. coincident particles separate (checked on the saved file below)
    "two coincident particles": ("PARTICLE 0 0 0 0 0 1 s=1\nPARTICLE 0 0 0 0 0 1 s=1\n"
                                 'ANIMATE 1000\nSAVE "pair.ply"\n', 0, ""),
    # 10. quadratic scripts: 80k lines took 26 s
    "80k lines of PARTICLE NUMBER": ("DEFAULT s=1\n" + "PARTICLE NUMBER\n" * 80_000, 0, ""),
    # 11. minor
    "UTF-8 BOM": ("\ufeffDEFAULT s=1\nPARTICLE NUMBER\n", 0, ""),
    "LOAD of a folder": ('LOAD "d.ply"\n', 1, "is a folder"),
    "SCRIPT of a folder": ('SCRIPT "d.surf"\n', 1, "is a folder"),
    "zero sweep vector": ("DEFAULT s=1\nCORRESPOND SEED 1 2 SWEEP 0 0 0 1 0 0\n", 1,
                          "sweep vector must not be 0 0 0"),
}

_DRIVER = textwrap.dedent("""
    import contextlib, io, json, os, sys, time
    from surfels.cli import app
    from surfels._cache import MESSAGE
    for name, folder in json.load(sys.stdin):
        os.chdir(folder)
        print(json.dumps({"start": name}), flush=True)
        out, err = io.StringIO(), io.StringIO()
        cpu = time.process_time()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                app(args=["run", "case.surf", "-q"], prog_name="surfels")
                code = 0
            except SystemExit as exc:
                code = exc.code
        cpu = time.process_time() - cpu
        lines = [ln for ln in err.getvalue().splitlines() if ln.strip() and ln != MESSAGE]
        text = out.getvalue()
        print(json.dumps({"name": name, "code": code, "stderr": lines, "cpu_s": cpu,
                          "stdout": text[:2000], "stdout_lines": len(text.splitlines())}),
              flush=True)
""")


def _ply(path, positions, sizes) -> None:
    """An ASCII particle file written by hand (``surfels.save`` refuses what these hold)."""
    rows = "\n".join(" ".join(f"{float(v):.17g}" for v in (*p, s))
                     for p, s in zip(positions, sizes))
    path.write_text(f"ply\nformat ascii 1.0\nelement vertex {len(sizes)}\nproperty double x\n"
                    "property double y\nproperty double z\nproperty double size\nend_header\n"
                    f"{rows}\n")


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    import os

    root = tmp_path_factory.mktemp("issue21")
    jobs = []
    for k, (name, (text, _, _)) in enumerate(CASES.items()):
        folder = root / f"case{k:02d}"
        folder.mkdir()
        (folder / "case.surf").write_text(text, encoding="utf-8")
        sphere = surfels.sphere(4.0)  # 73 particles, the first sent 1e20 away
        positions = sphere.positions.copy()
        positions[0] = [1e20, 0, 0]
        _ply(folder / "far73.ply", positions, sphere.sizes)
        _ply(folder / "tiny.ply", sphere.positions * 1e-38, np.full(sphere.n, 1e-38))
        os.symlink("/dev/zero", folder / "zero.ply")
        (folder / "d.ply").mkdir()
        (folder / "d.surf").mkdir()
        for i in range(243):
            (folder / f"nest{i}.surf").write_text(
                f'SCRIPT "nest{i + 1}.surf"\n' if i < 242 else "DEFAULT s=1\n")
        jobs.append((name, str(folder)))
    proc = subprocess.run([sys.executable, "-c", _DRIVER], input=json.dumps(jobs),
                          capture_output=True, text=True, timeout=600)
    found = {}
    last = None
    for line in proc.stdout.splitlines():
        if line.startswith("{"):
            r = json.loads(line)
            if "start" in r:
                last = r["start"]
            else:
                found[r["name"]] = r
    return {"by_name": found, "returncode": proc.returncode, "last": last,
            "stderr": proc.stderr[-3000:], "root": root,
            "folders": {name: root / f"case{k:02d}" for k, name in enumerate(CASES)}}


@pytest.mark.timeout(900)
@pytest.mark.parametrize("name", list(CASES))
def test_issue_21_script_reproducer_through_surfels_run(name, results):
    text, code, needle = CASES[name]
    r = results["by_name"].get(name)
    assert r is not None, (f"the child died (status {results['returncode']}, 139 / -11 is a "
                           f"segfault) while running {results['last']!r}: {results['stderr']}")
    assert r["code"] == code, r
    assert r["cpu_s"] < CPU_BOUND_S, r
    if code:
        assert len(r["stderr"]) == 1, r["stderr"]  # one line: no traceback, no warning
        line = r["stderr"][0]
        where = "nest62.surf:1:1: SCRIPT" if name == "243 nested SCRIPTs" else "case.surf:"
        assert line.startswith(f"error: {where}") and needle in line, line  # located
        assert "internal error" not in line and "Traceback" not in line
    else:
        assert r["stderr"] == [], r["stderr"]
    folder = results["folders"][name]
    assert not (folder / "x.ply").exists() and not (folder / "x.obj").exists()
    assert not [p.name for p in folder.iterdir() if ".surfels-" in p.name]  # no temp file
    if name == "two coincident particles":
        pair = surfels.load(folder / "pair.ply")
        assert pair.n == 2 and np.isfinite(pair.positions).all()
        assert np.linalg.norm(pair.positions[0] - pair.positions[1]) > 0.5  # pushed apart
    if name == "80k lines of PARTICLE NUMBER":
        assert r["stdout_lines"] == 80_000 and r["stdout"].split("\n", 1)[0] == "100"
    if name in ("UTF-8 BOM", "DEFAULT s=1 + s=1e-4, ANIMATE"):
        assert r["stdout"].split() == [{"UTF-8 BOM": "100"}.get(name, "101")]
