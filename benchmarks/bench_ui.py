"""Benchmark: live scene updates of the web UI for a 10k-particle system.

Starts a UIApp on 127.0.0.1 (a free port), connects headless chromium to it when
/usr/bin/chromium and playwright are there (so the updates really go over the
websocket to a rendering page), and measures:

1. push rate: full scene updates (positions, orientations, sizes, colors of every
   disc) per second, each one flushed to the client;
2. live rate while a console ANIMATE runs: redraws per second (capped at
   ``UIApp.max_rate`` = 60) and physics steps per second;
3. the page's own frame rate meanwhile (requestAnimationFrame count), when a page is
   connected.

Usage:
    python benchmarks/bench_ui.py [--n 10000] [--frames 100] [--steps 200] [--no-browser]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=10000)
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--no-browser", action="store_true")
    args = ap.parse_args()

    import surfels
    from surfels.ui.app import UIApp

    a = surfels.rest_spacing(1.0)
    radius = math.sqrt(args.n * (math.sqrt(3) / 2) * a * a / (4 * math.pi))
    app = UIApp(port=0)
    app.submit(f"MAKE_SPHERE s=1 RADIUS_EQUAL {radius:.4f}")
    app.wait_idle(600)
    n = app.session.system.n
    pw = browser = page = None
    if not args.no_browser:
        try:
            from playwright.sync_api import sync_playwright

            pw = sync_playwright().start()
            browser = pw.chromium.launch(executable_path="/usr/bin/chromium", headless=True,
                                         args=["--no-sandbox", "--disable-gpu"])
            page = browser.new_page(viewport={"width": 1200, "height": 800})
            page.goto(app.url)
            page.wait_for_selector("canvas[data-engine]", timeout=60000)
            page.get_by_text(f"{n} particles").first.wait_for(timeout=60000)
            page.evaluate("window.__frames = 0; (function f(){ window.__frames++; "
                          "requestAnimationFrame(f); })()")
        except Exception as exc:  # noqa: BLE001 - benchmark runs without a browser too
            print(f"(no browser: {exc})")
            page = None
    print(f"system: {n} particles; browser connected: {page is not None}")

    s = app.session.system
    rng = np.random.default_rng(0)
    base = s.positions.copy()
    with app.lock:
        t = time.perf_counter()
        for _ in range(args.frames):
            s.positions = base + rng.normal(scale=0.01, size=base.shape)
            app.redraw(live="bench")
            app.server.flush()
        dt = time.perf_counter() - t
        s.positions = base
    print(f"push rate: {args.frames / dt:.1f} full updates/s ({1000 * dt / args.frames:.1f} ms each)")

    app.max_rate = 60.0
    time.sleep(2.0)
    r0, f0 = app.redraws, page.evaluate("window.__frames") if page else 0
    t = time.perf_counter()
    app.submit(f"ANIMATE {args.steps}")
    app.wait_idle(3600)
    dt = time.perf_counter() - t
    redraws = app.redraws - r0
    line = (f"live during ANIMATE {args.steps}: {redraws / dt:.1f} redraws/s, "
            f"{args.steps / dt:.1f} steps/s ({dt:.2f} s)")
    if page:
        line += (f"; the page drew {(page.evaluate('window.__frames') - f0) / dt:.1f} frames/s "
                 "(requestAnimationFrame, software WebGL)")
    print(line)
    if page:
        browser.close()
        pw.stop()
    app.close()


if __name__ == "__main__":
    main()
