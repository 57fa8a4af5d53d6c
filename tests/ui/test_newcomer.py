"""The web UI as a newcomer meets it (issue 20, item 2), in headless chromium.

A script with two systems: the page shows both at once, after a reload too; the camera
frames what a LOAD or a volume sample brings, in one try; Enter runs a console line
and the newest line is in view; STOP freezes the morph's iteration counter within half
a second and shows "paused", while the camera and the view still act; MORPH n prints a
summary; numbers in commands keep 6 significant digits; output folders are created.
"""

from __future__ import annotations

import re
import time

import numpy as np

import surfels

TWO_SYSTEMS = ("MAKE_SPHERE -9 0 0 s=1 RADIUS_EQUAL 5\n"
               "FOCUS 2\n"
               "MAKE_TORUS 6 2.5 9 0 0 SIZE = 1\n"
               "FOCUS 1\n")
NUMBER = re.compile(r"(?<![\w.])[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?")


def _masks(img):
    r, g, b = (img[..., c].astype(int) for c in range(3))
    blue = (b > 150) & (b - r > 60) & (b - g > 30)       # system 1
    red = (r > 150) & (r - g > 60) & (r - b > 60)        # system 2
    return blue, red


def _scene_pixels(ui, tag: str, want: int = 1500, timeout: float = 20.0):
    """(blue, red) disc pixel counts left of the panel, once both reach ``want`` (or at
    the timeout)."""
    import imageio.v3 as iio

    end = time.monotonic() + timeout
    while True:
        img = iio.imread(ui.shot(tag))[:, :850, :3]
        blue, red = _masks(img)
        counts = int(blue.sum()), int(red.sum())
        if min(counts) >= want or time.monotonic() > end:
            return counts
        time.sleep(0.3)


def _load_two_systems(ui, tmp_path):
    script = tmp_path / "two.surf"
    script.write_text(TWO_SYSTEMS)
    ui.app.submit(f'SCRIPT "{script}"')
    ui.idle(timeout=60)
    assert sorted(s.n for s in ui.app.session.systems.values())[0] > 100


def test_two_systems_show_at_once_and_after_a_reload(ui, tmp_path):
    _load_two_systems(ui, tmp_path)
    blue, red = _scene_pixels(ui, "loaded")
    assert blue >= 1500 and red >= 1500, (blue, red)
    ui.page.reload()
    ui.page.wait_for_selector("canvas[data-engine]", timeout=30000)
    ui.page.get_by_text("Connected").first.wait_for(timeout=30000)
    blue, red = _scene_pixels(ui, "reloaded")                # no click, no Reset camera
    assert blue >= 1500 and red >= 1500, (blue, red)
    center, _ = ui.app._bounds()
    cam = next(iter(ui.app.server.get_clients().values())).camera
    np.testing.assert_allclose(cam.look_at, center, atol=1e-3)


def test_camera_frames_what_a_load_or_a_sample_brings(ui, tmp_path):
    ui.button("Default surface")
    ui.idle()
    far = surfels.sphere(6.0, center=(250.0, 40.0, -30.0))
    surfels.save(far, tmp_path / "far.ply")
    ui.fill("Path", tmp_path / "far.ply")
    ui.button("Open")
    ui.idle()
    center, radius = ui.app._bounds()
    assert center[0] > 100                                   # the scene now spans both
    cam = next(iter(ui.app.server.get_clients().values())).camera
    time.sleep(1.0)                                          # the page reports its camera
    np.testing.assert_allclose(cam.look_at, center, atol=1e-3)
    blue, _ = _scene_pixels(ui, "after-load", want=300)
    assert blue >= 300
    # a sampled volume, far from everything: framed again, at once
    g = np.mgrid[:40, :40, :40].astype(float)
    vol = 12.0 - np.linalg.norm(g - 19.5, axis=0)            # > 0 inside a ball
    np.save(tmp_path / "ball.npy", vol)
    ui.button("Select all")
    ui.idle()
    ui.button("Delete selected")                             # system 1 emptied
    ui.fill("Path", tmp_path / "ball.npy")
    ui.button("Sample volume")
    ui.idle(timeout=120)
    assert ui.app.session.history[-1].startswith('VOLUME "')
    center, radius = ui.app._bounds()
    time.sleep(1.0)
    np.testing.assert_allclose(cam.look_at, center, atol=1e-3)
    position, look_at, _ = ui.app.camera_pose()
    np.testing.assert_allclose(cam.position, position, atol=1e-3)
    blue, _ = _scene_pixels(ui, "after-sample", want=3000)
    assert blue >= 3000                                      # the whole ball, not half


def _console_block(ui):
    return ui.page.locator("pre", has_text="> ").last


def test_enter_runs_a_console_line_and_the_newest_line_is_in_view(ui):
    ui.button("Default surface")
    ui.idle()
    for k in range(25):                                      # more lines than shown
        ui.app.console.log(f"filler {k}")
    box = ui.inputs("Command").first
    box.fill("PARTICLE NUMBER")
    box.press("Enter")                                       # no click
    ui.idle()
    assert ui.app.session.history[-1] == "PARTICLE NUMBER"
    ui.wait_text("> PARTICLE NUMBER")
    assert box.input_value() == ""                           # emptied for the next line
    block = _console_block(ui)
    lines = block.inner_text().strip().splitlines()
    assert lines[-2:] == ["> PARTICLE NUMBER", "100"]        # newest last, over the input
    view = ui.page.viewport_size["height"]
    last = block.bounding_box()
    bottom = last["y"] + last["height"]
    assert 0 < bottom <= view, bottom                        # the newest line is in view
    assert box.bounding_box()["y"] >= bottom - 1             # right above the input
    ui.button("Run command")                                 # an empty line runs nothing
    ui.idle()
    assert ui.app.session.history[-1] == "PARTICLE NUMBER"


def _counter(ui) -> int:
    text = ui.page.get_by_text(re.compile(r"^morph.*: \d+ / \d+")).first.inner_text()
    return int(re.search(r"(\d+) / \d+", text).group(1))


def test_stop_freezes_the_morph_at_once_and_the_camera_still_acts(ui, tmp_path):
    _load_two_systems(ui, tmp_path)
    # far more iterations than a fast host runs while the test clicks (one CI host ran
    # 2,257 before the STOP landed and the last 743 within the second after GO)
    ui.app.submit("MORPH 100000")
    end = time.monotonic() + 60
    while time.monotonic() < end:
        run = getattr(ui.app.session, "morph_run", None)
        if run is not None and run.morph.iteration >= 30:
            break
        time.sleep(0.05)
    m = ui.app.session.morph_run.morph
    assert 30 <= m.iteration < 100000
    ui.page.get_by_text("Morph", exact=True).first.scroll_into_view_if_needed()
    # headless chromium draws in software and lags behind 60 updates/s: force the click
    # out at once instead of waiting for the button to look idle
    ui.page.get_by_role("button", name="STOP", exact=True).click(force=True)
    time.sleep(0.5)
    assert ui.app.session.paused
    (_, asked, t_asked), (_, paused, t_paused) = ui.app.pause_events[-2:]
    assert paused - asked <= 1 and t_paused - t_asked < 0.5  # within one iteration
    # The page shows it as soon as it has drawn what it was sent: at once with a GPU, but a
    # software-drawn page on a loaded host lags (1.6-2.3 s after the pause at load 7-9, its
    # own clicks 5-9 s): allow for that lag, not for a morph that goes on.
    ui.page.get_by_text("paused", exact=True).first.wait_for(timeout=10000)
    it, shown = m.iteration, _counter(ui)
    time.sleep(1.0)
    assert m.iteration == it and _counter(ui) == shown       # frozen
    assert abs(shown - it) <= 1
    # camera and view act while the morph is paused
    fits = ui.app.fits
    ui.button("Reset camera")
    deadline = time.monotonic() + 5
    while ui.app.fits == fits and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ui.app.fits > fits
    ui.page.get_by_text("Rendering", exact=True).click()
    ui.choose("Show", "all")
    deadline = time.monotonic() + 10
    while not ui.app._surfaces and time.monotonic() < deadline:
        time.sleep(0.05)
    assert ui.app._surfaces, (ui.app.show, ui.app.panels.show.value,
                              ui.app.console.text().splitlines()[-5:])
    assert m.iteration == it                                 # drawn, still paused
    ui.button("GO")
    time.sleep(1.0)
    assert m.iteration > it and ui.app.busy
    ui.button("STOP")                                        # the fixture closes the UI


def test_morph_n_prints_a_summary(ui, tmp_path):
    _load_two_systems(ui, tmp_path)
    ui.console("MORPH 20")
    ui.idle(timeout=120)
    lines = ui.app.console.text().splitlines()
    after = lines[lines.index("> MORPH 20") + 1:]
    assert any(line.startswith("morph:") and "particles" in line for line in after), after
    ui.wait_text("morph:")


def _significant_digits(token: str) -> int:
    mantissa = re.split(r"[eE]", token.lstrip("+-"))[0].replace(".", "").lstrip("0")
    return len(mantissa.rstrip("0")) if "." not in token else len(mantissa)


def test_echoed_numbers_have_six_significant_digits(ui):
    ui.button("Default surface")
    ui.idle()
    ui.console("ROTATE AXIS 1 1 0 ANGLE 33.3333")              # irrational coordinates
    ui.idle()
    ui.click_canvas()
    ui.idle()
    assert ui.app.session.system.selected.sum() == 1
    ui.choose("Tool", "push sphere")
    ui.idle()
    ui.fill("Tool position", "1.2", index=2)                 # typed in the page
    ui.idle(timeout=90)
    ui.app.move_tool([1 / 3, 2 / 3, 1.23456789])             # as a gizmo drag sends it
    ui.idle(timeout=90)
    echoed = [h for h in ui.app.session.history if h.split()[0] in
              ("HIGHLIGHT", "PUSH_SPHERE", "FOCUS")]
    assert any(h.startswith("HIGHLIGHT") for h in echoed)
    push = [h for h in echoed if h.startswith("PUSH_SPHERE")]
    assert len(push) == 2 and push[-1].split(" TO ")[1].startswith("0.333333 0.666667 1.23457 ")
    np.testing.assert_array_equal(ui.app.tool_pos, [0.333333, 0.666667, 1.23457])
    for line in echoed:
        for tok in NUMBER.finditer(line):
            assert _significant_digits(tok.group(0)) <= 6, line
        assert "-0 " not in line + " " and "-0.0" not in line, line
    for box in range(3):
        assert ui.inputs("Tool position").nth(box).input_value() not in ("-0", "-0.0")


def test_output_folders_are_created(ui, tmp_path):
    _load_two_systems(ui, tmp_path)
    out = tmp_path / "new" / "saved" / "sphere.ply"
    ui.fill("Path", out)
    ui.button("Save")
    ui.idle()
    assert surfels.load(out).n == ui.app.session.system.n
    hist = tmp_path / "newer" / "history" / "h.surf"
    ui.fill("Path", hist)
    ui.button("Save history")
    ui.idle()
    assert hist.read_text().splitlines()[-1].startswith("SAVE ")
    base = tmp_path / "frames" / "deep" / "f"
    ui.page.get_by_text("Morph", exact=True).first.scroll_into_view_if_needed()
    ui.fill("Frame output", base)
    ui.button("Run morph")
    first = base.parent / "f_0000.ply"
    deadline = time.monotonic() + 60
    while not first.is_file() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert first.is_file() and not ui.app.last_error, ui.app.last_error
    ui.button("STOP")                                        # the fixture closes the UI
