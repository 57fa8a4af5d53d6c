"""Playwright fixtures: Debian's /usr/bin/chromium, headless, against a UIApp on 127.0.0.1.

The tests skip (with the reason) when chromium or the playwright package is missing;
scripts/test.sh installs chromium. Screenshots go to test-artifacts/ui/.
"""

from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

import pytest

CHROMIUM = os.environ.get("SURFELS_CHROMIUM", "/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic"]
ARTIFACTS = Path(__file__).resolve().parents[2] / "test-artifacts" / "ui"
VIEW = {"width": 1200, "height": 800}
CENTER = (430, 400)  # canvas point the fitted camera looks at is (600, 400); panel is right


def _why_skip() -> str | None:
    if not (os.path.isfile(CHROMIUM) or shutil.which(CHROMIUM)):
        return f"{CHROMIUM} not found (apt-get install chromium; scripts/test.sh does it)"
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "the playwright package is not installed (pip install playwright)"
    try:
        import viser  # noqa: F401
    except ImportError:
        return "viser is not installed"
    return None


@pytest.fixture(scope="session")
def browser():
    why = _why_skip()
    if why:
        pytest.skip(why)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        yield b
        b.close()


class UI:
    """A running UIApp and a page connected to it."""

    def __init__(self, app, page, name: str):
        self.app, self.page, self.name = app, page, name

    # page helpers ------------------------------------------------------
    def button(self, name: str) -> None:
        self.page.get_by_role("button", name=name, exact=True).click()

    def inputs(self, label: str):
        return self.page.locator(
            f"xpath=//label[normalize-space()='{label}']"
            "/ancestor::div[contains(@class,'mantine-Flex-root')][1]//input")

    def fill(self, label: str, value, index: int = 0) -> None:
        box = self.inputs(label).nth(index)
        box.fill(str(value))
        box.press("Enter")

    def choose(self, label: str, option: str) -> None:
        self.inputs(label).first.click()
        self.page.get_by_role("option", name=option, exact=True).click()

    def console(self, text: str) -> None:
        """Type a console line and press Enter (which runs it)."""
        self.fill("Command", text)

    def click_canvas(self, dx: float = 0.0, dy: float = 0.0, shift: bool = False) -> None:
        self.page.locator("canvas[data-engine]").click(
            position={"x": 600 + dx, "y": 400 + dy}, modifiers=["Shift"] if shift else None)

    def project(self, point) -> tuple[float, float]:
        """Page pixel of a world point, through the connected page's camera (pinhole)."""
        import numpy as np

        cam = next(iter(self.app.server.get_clients().values())).camera
        pos, look, up = (np.asarray(v, dtype=float) for v in (cam.position, cam.look_at,
                                                               cam.up_direction))
        f = (look - pos) / np.linalg.norm(look - pos)
        r = np.cross(f, up)
        r /= np.linalg.norm(r)
        u = np.cross(r, f)
        d = np.asarray(point, dtype=float) - pos
        t = np.tan(cam.fov / 2)
        w, h = VIEW["width"], VIEW["height"]
        return (w / 2 + (d @ r) / (d @ f) / (t * cam.aspect) * w / 2,
                h / 2 - (d @ u) / (d @ f) / t * h / 2)

    def idle(self, timeout: float = 60.0, settle: float = 0.3) -> None:
        """Wait for the page's messages to arrive and every job to finish."""
        time.sleep(settle)
        assert self.app.wait_idle(timeout), "the UI worker did not finish in time"

    def wait_text(self, text: str, timeout: float = 20.0) -> None:
        self.page.get_by_text(text).first.wait_for(timeout=timeout * 1000)

    def shot(self, tag: str) -> Path:
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        path = ARTIFACTS / f"{self.name}-{tag}.png"
        self.page.screenshot(path=str(path))
        return path


@pytest.fixture
def ui(browser, request):
    from surfels.ui.app import UIApp

    app = UIApp(port=0)
    page = browser.new_page(viewport=VIEW)
    try:
        page.goto(app.url)
        page.wait_for_selector("canvas[data-engine]", timeout=30000)
        page.get_by_text("Connected").first.wait_for(timeout=30000)
        yield UI(app, page, request.node.name)
    finally:
        page.close()
        app.close()
