"""The web UI in headless chromium: every acceptance item of issue 9."""

from __future__ import annotations

import time

import numpy as np
import pytest

from surfels.session import Session


def _default_surface(ui) -> None:
    ui.button("Default surface")
    ui.idle()
    ui.wait_text("100 particles")


def test_page_loads_and_scene_renders(ui):
    import imageio.v3 as iio

    _default_surface(ui)
    assert ui.app.session.system.n == 100
    assert "> DEFAULT s=1" in ui.app.console.text().splitlines()
    deadline = time.monotonic() + 20
    while True:                                             # the page renders in its own time
        img = iio.imread(ui.shot("default-surface"))[:, :850, :3].astype(int)  # left of the panel
        r, g, b = img[..., 0], img[..., 1], img[..., 2]
        blue = (b > 150) & (b - r > 60) & (b - g > 30)    # system 1's discs
        if blue.sum() > 5000 or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    assert blue.sum() > 5000, f"only {blue.sum()} disc-colored pixels: scene not rendered"
    assert img.std() > 20


def test_click_selects_nearest_particle_and_shift_adds(ui):
    _default_surface(ui)
    s = ui.app.session.system
    ui.click_canvas()
    ui.idle()
    assert s.selected.sum() == 1
    o, d = ui.app.last_ray
    d = d / np.linalg.norm(d)
    rel = s.positions - o
    perp = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
    i = int(np.flatnonzero(s.selected)[0])
    assert perp[i] <= s.radii[i]                            # the ray goes through its disc
    assert perp[i] == pytest.approx(perp.min())             # nothing else is nearer the ray
    ui.wait_text("1 selected")
    ui.click_canvas(dx=70, shift=True)
    ui.idle()
    assert s.selected.sum() == 2 and s.selected[i]
    ui.wait_text("2 selected")
    ui.shot("selected")
    ui.click_canvas(dx=-70)                                 # a plain click replaces
    ui.idle()
    assert s.selected.sum() == 1 and not s.selected[i]
    # dragging the selection's handle (its x arrow) applies a force to the selection
    j = int(np.flatnonzero(s.selected)[0])
    before = s.positions[j].copy()
    x, y = ui.project(before + [0.7 * 1.5, 0, 0])
    ui.page.mouse.move(x, y)
    ui.page.mouse.down()
    for k in range(1, 11):
        ui.page.mouse.move(x + 4 * k, y)
        time.sleep(0.03)
    ui.page.mouse.up()
    ui.idle()
    assert any(h.startswith("DRAG ") for h in ui.app.session.history)
    assert s.positions[j, 0] > before[0] + 0.05             # pulled toward +x


def test_console_animate_runs_with_live_updates(ui):
    _default_surface(ui)
    ui.app.max_rate = 1e6                                   # redraw at every step
    before = ui.app.session.system.positions.copy()
    redraws = ui.app.redraws
    ui.console("ANIMATE 20")
    ui.idle()
    assert ui.app.session.simulation(1).iteration == 20
    assert ui.app.redraws - redraws >= 20                   # live, not only at the end
    assert not np.allclose(before, ui.app.session.system.positions)
    ui.wait_text("> ANIMATE 20")
    assert ui.app.session.history[-1] == "ANIMATE 20"


def test_push_sphere_moved_into_sheet_makes_a_dent(ui):
    _default_surface(ui)
    ui.choose("Tool", "push sphere")
    ui.idle()
    start = ui.app.tool_pos.copy()
    assert start[2] > ui.app.tool_radius                    # placed above the sheet
    # grab the gizmo's z arrow in the page and drag it down into the sheet
    x, y = ui.project(start + [0, 0, 0.7 * max(2.0, ui.app.tool_radius)])
    ui.page.mouse.move(x, y)
    ui.page.mouse.down()
    for k in range(1, 80):
        ui.page.mouse.move(x, y + 2 * k)
        time.sleep(0.03)
        target = ui.app._tool_target
        if target is not None and target[2] < 1.2:
            break
    ui.page.mouse.up()
    ui.idle(timeout=90)
    moves = [h for h in ui.app.session.history if h.startswith("PUSH_SPHERE")]
    assert len(moves) >= 2                                  # it acts as it moves
    assert -0.5 < ui.app.tool_pos[2] < 1.2
    ui.fill("Tool position", 1.0, index=2)                  # or typed in the Tools folder
    ui.idle(timeout=90)
    assert ui.app.tool_pos[2] == pytest.approx(1.0)
    assert ui.app.session.history[-1].startswith("PUSH_SPHERE")
    p = ui.app.session.system.positions
    rho = np.linalg.norm(p[:, :2] - start[:2], axis=1)
    assert p[rho < 1.5, 2].max() < -1.0                     # pushed down under the sphere
    assert np.abs(p[rho > 6.0, 2]).max() < 0.5              # the rim stays in the plane
    ui.shot("dent")


def test_seed_pair_picked_in_page_and_morph_reaches_the_end(ui, tmp_path):
    for line in ("DEFAULT s=1", "FOCUS 2", "DEFAULT s=1", "ROTATE AXIS 1 0 0 ANGLE 30",
                 "FOCUS 1"):
        ui.console(line)
        ui.idle()
    assert [s.n for s in ui.app.session.systems.values()] == [100, 100]
    ui.app.call(ui.app.fit_camera)
    ui.button("Pick seed pair")
    ui.idle()
    for dx in (0, 90, 0, 90):        # source particle, its sweep point, destination, sweep
        ui.click_canvas(dx=dx)
        ui.idle()
    seeds = getattr(ui.app.session, "morph_seeds", [])
    assert len(seeds) == 1
    assert ui.app.session.history[-1].startswith("CORRESPOND SEED")
    sweep = np.asarray(seeds[0].source_sweep, dtype=float)
    n0 = ui.app.session.systems[1].normals[seeds[0].source]
    assert abs(sweep @ n0) < 1e-6 * np.linalg.norm(sweep)   # in the particle's plane
    ui.shot("seeds")
    ui.fill("Frame output", tmp_path / "frames")
    redraws = ui.app.redraws
    ui.button("Run morph")
    ui.idle(timeout=120)
    text = ui.app.console.text()
    assert "morph: converged" in text, text[-500:]
    assert ui.app.redraws - redraws >= 3                    # live frames, not only the end
    import surfels

    frames = sorted(tmp_path.glob("frames_*.ply"))
    assert len(frames) >= 2
    last = surfels.load(frames[-1])                          # the end is what the page shows
    shown = ui.app.session.systems[1]
    assert last.n == shown.n
    np.testing.assert_allclose(last.positions * last.scale, shown.positions * shown.scale,
                               atol=1e-4)
    ui.shot("morphed")


def test_saved_history_replays_to_the_same_state(ui, tmp_path):
    _default_surface(ui)
    ui.click_canvas()
    ui.idle()
    ui.button("Delete selected")
    ui.idle()
    ui.console("ANIMATE 5")
    ui.idle()
    n = ui.app.session.system.n
    assert n == 99
    out = tmp_path / "history.surf"
    ui.fill("Path", out)
    ui.button("Save history")
    ui.idle()
    assert out.is_file()
    replay = Session()
    replay.run_script(out)
    assert replay.system.n == n
    np.testing.assert_allclose(replay.system.positions, ui.app.session.system.positions, atol=1e-9)


def test_bad_paths_show_an_error_and_change_nothing(ui, tmp_path):
    _default_surface(ui)
    junk = tmp_path / "junk.ply"
    junk.write_bytes(b"not a ply file at all\n\x00\x01")
    other = tmp_path / "model.xyzzy"
    other.write_text("1 2 3\n")
    before = ui.app.session.snapshot()
    for path in (tmp_path / "nope.ply", junk, other):      # missing, unreadable, unsupported
        ui.fill("Path", path)
        ui.button("Open")
        ui.idle()
        assert ui.app.last_error and path.name in ui.app.last_error
        ui.wait_text(f"{path.name}")
        assert ui.page.locator("strong", has_text="Error:").count() == 1
        assert ui.app.session.snapshot() == before         # the session went on unchanged
    ui.shot("error")
    ui.button("Select all")                                 # ... and still works
    ui.idle()
    assert ui.app.session.system.selected.all()
    ui.page.locator("strong", has_text="Error:").wait_for(state="detached", timeout=10000)


def test_surface_shaded_and_wireframe(ui):
    ui.console("MAKE_SPHERE s=1 RADIUS_EQUAL 4")
    ui.idle()
    ui.page.get_by_text("Rendering", exact=True).click()
    ui.choose("Show", "all")
    ui.idle()
    h, key, _ = ui.app._surfaces[1]
    assert len(h.faces) > ui.app.session.system.n           # a closed triangulated surface
    assert not h.wireframe and ui.app._handles[1][0].visible
    ui.shot("surface-shaded")
    ui.choose("Surface", "wireframe")
    ui.idle()
    assert ui.app._surfaces[1][0].wireframe
    ui.choose("Show", "surface")
    ui.idle()
    assert not ui.app._handles[1][0].visible                # particles hidden
    ui.shot("surface-wireframe")


def test_stop_and_go_pause_a_running_command(ui):
    _default_surface(ui)
    ui.page.get_by_text("Morph", exact=True).first.scroll_into_view_if_needed()
    ui.button("STOP")                                       # idle: the flag is set
    ui.idle()
    assert ui.app.session.paused
    ui.console("ANIMATE 300")                               # starts paused
    ui.wait_text("ANIMATE (paused: GO resumes)")            # the progress line, in the page
    sim = ui.app.session.simulation(1)
    paused_at = sim.iteration
    time.sleep(0.5)
    assert ui.app.busy and sim.iteration == paused_at < 300
    ui.button("GO")                                         # while it runs: at once
    ui.idle(timeout=90)
    assert sim.iteration == 300 and not ui.app.session.paused
    assert ui.app.session.history[-2:] == ["STOP", "ANIMATE 300"]


def _listening_addresses(port: int) -> set[str]:
    out = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            f = line.split()
            addr, p = f[1].rsplit(":", 1)
            if int(p, 16) == port and f[3] == "0A":           # LISTEN
                out.add(addr)
    return out


def test_cli_serves_script_on_localhost(browser, tmp_path):
    import socket
    import subprocess
    import sys

    script = tmp_path / "start.surf"
    script.write_text("DEFAULT s=1\nANIMATE 2\n")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    proc = subprocess.Popen([sys.executable, "-c", "from surfels.cli import app; app()", "ui",
                             str(script), "--port", str(port)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    page = browser.new_page(viewport={"width": 1200, "height": 800})
    try:
        line = ""
        deadline = time.monotonic() + 60
        while "serving" not in line and time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line or proc.poll() is None, "surfels ui exited early"
        assert f"http://127.0.0.1:{port}" in line
        assert _listening_addresses(port) <= {"0100007F", "00000000000000000000000001000000"}
        page.goto(f"http://127.0.0.1:{port}")
        page.get_by_text("100 particles").first.wait_for(timeout=60000)
        page.get_by_text("start.surf").first.wait_for(timeout=30000)   # echoed SCRIPT line
    finally:
        page.close()
        proc.terminate()
        proc.wait(timeout=20)
