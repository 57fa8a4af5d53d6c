"""The web UI's server: a viser scene of the session's particle systems (thesis §6.1).

One source of truth: every action the page takes (a menu button, a click, a tool
moved by its gizmo, a console line) becomes script text run by ONE worker thread
through ``Session.run_string`` under ``UIApp.lock``; it is echoed in the console and
lands in ``Session.history`` (save it from File > Save history; it replays to the same
state). Long commands (ANIMATE, MORPH, tool sweeps) report progress through the
Session's progress factory; the UI's factory redraws the scene from inside the worker
(so the arrays are consistent), at most ``max_rate`` times a second, and honours
STOP / GO, which the page sends while a command runs (they bypass the queue).

The scene (drawn by ``surfels.ui.scene``; the Tools menu is ``surfels.ui.tool_controls``):
each system is one batched mesh of discs (a 16-gon, oriented by the
normals, scaled by the radii), colored by the particles' own colors when the system has
some (``ParticleSystem.colors``; Rendering > Colors picks "own" or "system" instead of
"auto"), else by system, the selection in yellow; the
triangulated surface (``surfels.triangulate``) shaded or as wireframe when the
Rendering folder says so.
"""

from __future__ import annotations

import math
import queue
import threading
import time
from pathlib import Path
from typing import Callable

import numpy as np

from ..errors import SurfelsError
from ..session import Session
from .choices import DIGITS, _fmt, _round  # noqa: F401
from .console import Console
from .picking import pick_in_systems, ray_plane
from .scene import (SELECTED_COLOR, SYSTEM_COLORS, SceneView, disc_geometry,  # noqa: F401
                    display_colors, normals_to_wxyz)
from .tool_controls import ToolControls, _rounded, _vec

__all__ = ["UIApp", "disc_geometry", "display_colors", "normals_to_wxyz", "SYSTEM_COLORS"]

#: Commands after which the camera frames the scene (they bring new geometry).
FRAMING_WORDS = ("LOAD", "VOLUME", "MESH", "SCRIPT", "DEFAULT", "MAKE_SPHERE", "MAKE_TORUS",
                 "VISUALIZE")


class UIClosed(SurfelsError):
    """A long command was interrupted because the UI is closing."""


def _frames_scene(text: str) -> bool:
    """Whether a command line brings new geometry (the camera then frames the scene)."""
    return any(line.split()[0].upper() in FRAMING_WORDS
               for line in str(text).splitlines() if line.split())


class _LiveProgress:
    """The Session progress reporter of the UI: redraws the scene and honours STOP / GO."""

    def __init__(self, app: "UIApp", description: str, total: int):
        self.app, self.description, self.total = app, description, total

    def __enter__(self):
        self.app._set_progress(self.description, 0, self.total)
        return self

    def __exit__(self, *exc):
        self.app._set_progress(self.description, self.total, self.total, finished=True)
        return False

    def update(self, done: int) -> None:
        """Called by the session after each step (in the worker thread, lock held):
        runs what the page sent meanwhile (STOP / GO, camera and view actions), waits
        while paused, redraws at most ``max_rate`` times a second."""
        app = self.app
        app.progress_done = done
        app._run_interrupts(live=self.description)
        if app.session.paused:
            app.pause_events.append(("paused", done, time.perf_counter()))
            # the paused state first (the counter, then the word): two small messages, not
            # queued behind a scene update
            app._set_progress(f"{self.description} (paused: GO resumes)", done, self.total)
            app.panels.show_paused(True)
            app.redraw(live=self.description)
            while app.session.paused and not app._closing:
                time.sleep(0.02)
                app._run_interrupts(live=self.description)
            app.panels.show_paused(False)
            app._set_progress(self.description, done, self.total)
        if app._closing:
            raise UIClosed("the UI is closing: command interrupted")
        now = time.perf_counter()
        if now - app._last_live >= 1.0 / app.max_rate:
            app._last_live = now
            app.redraw(live=self.description)
            app._set_progress(self.description, done, self.total)


class UIApp(SceneView, ToolControls):
    """The interactive environment: a viser server over one Session.

    Args:
        session: the Session to drive (a new one by default).
        host: interface to bind (127.0.0.1: this machine only).
        port: TCP port (0: a free one).
        max_rate: most scene redraws per second while a command runs.

    Attributes:
        session, lock, console, server: the pieces; ``url`` the page.
        redraws: how many scene redraws happened (``redraw_times`` their times).
        fits: how many times the camera framed the scene.
        pause_events: ("asked", step, time) when a STOP reached a running command and
            ("paused", step, time) when it took effect.
        last_error: message of the last failed command ('' if none since).
    """

    def __init__(self, session: Session | None = None, host: str = "127.0.0.1", port: int = 8080,
                 max_rate: float = 60.0):
        import viser

        if port == 0:
            import socket

            with socket.socket() as s:
                s.bind((host, 0))
                port = s.getsockname()[1]
        self.console = Console()
        self.session = session or Session()
        self.session.stdout = self.console
        self.session.progress_factory = lambda d, t: _LiveProgress(self, d, t)
        self.session.report_every = 1  # a live frame and the queued clicks after each step
        self.session.ui = self
        self.lock = threading.RLock()
        self.max_rate = float(max_rate)
        self.server = viser.ViserServer(host=host, port=port, verbose=False)
        self.host, self.port = host, self.server.get_port()
        self.url = f"http://{host}:{self.port}"
        self.server.scene.set_up_direction("+z")
        self.server.scene.configure_environment_map(None)
        self.server.scene.add_light_directional("/sun", intensity=2.0, wxyz=(1.0, 0.0, 0.0, 0.0))
        self.server.scene.add_light_ambient("/ambient", intensity=0.6)
        self.redraws = 0
        self.fits = 0
        self.progress_done = 0            # the running command's last reported step
        self.pause_events: list[tuple[str, int, float]] = []   # (asked|paused, step, time)
        self.fov_deg = 75.0               # viser's vertical field of view
        self.redraw_times: list[float] = []
        self.last_error = ""
        self._last_ok = True
        self.show = "particles"          # particles | surface | all
        self.wireframe = False
        self.color_mode = "auto"         # COLOR_MODES
        self._handles: dict[int, tuple] = {}
        self._surfaces: dict[int, tuple] = {}
        self._last_live = 0.0
        self._jobs: queue.Queue = queue.Queue()
        self._interrupts: queue.Queue = queue.Queue()
        self._busy = threading.Event()
        self._running_command = False
        self._closing = False
        # tools
        self.tool = "none"
        self.tool_radius = 3.0
        self.tool_grow_size = 1.0
        self.tool_steps_per_unit = 10.0
        self.tool_pos = np.zeros(3)
        self._tool_target: np.ndarray | None = None
        self._tool_pending = False
        self.drag_gain = 1.0
        self.drag_steps = 20
        self._drag_anchor: np.ndarray | None = None
        self._drag_target: np.ndarray | None = None
        self._drag_pending = False
        # seed picking: None, or the step 0..3 of (source particle, its sweep point,
        # destination particle, its sweep point)
        self.seed_step: int | None = None
        self.last_ray: tuple[np.ndarray, np.ndarray] | None = None
        self._seed: list = []
        self._sphere = self._gizmo = self._drag_gizmo = None
        from .panels import build_panels

        self.panels = build_panels(self)
        self.server.scene.on_click()(lambda e: self._on_click(e, add=False))
        self.server.scene.on_click(modifier="shift")(lambda e: self._on_click(e, add=True))
        self.server.on_client_connect(self._on_connect)
        self._worker = threading.Thread(target=self._work, name="surfels-ui-worker", daemon=True)
        self._worker.start()
        self.redraw()

    # ------------------------------------------------------------ commands
    def submit(self, text: str) -> None:
        """Run script text through the session (queued; STOP / GO and CAMERA RESET act
        at once, between two steps of a running command)."""
        text = str(text).strip()
        if not text:
            return
        words = text.upper().split()
        if words in (["STOP"], ["GO"], ["CAMERA", "RESET"]) and self.busy:
            if words == ["STOP"]:
                self.pause_events.append(("asked", self.progress_done, time.perf_counter()))
            # queued before the echo: sending the echo to the page takes longer than a
            # fast morph iteration (STOP asked at 795 took effect at 798 when echoed first)
            self.interject(text)
            self.console.log(f"> {text}")
            return
        self._jobs.put(("text", text))

    def call(self, fn: Callable[[], None]) -> None:
        """Run ``fn()`` in the worker (under the lock, after the queued commands)."""
        self._jobs.put(("call", fn))

    def interject(self, item) -> None:
        """Run ``item`` (script text or a callable) in the worker at once: between two
        steps of the command that is running (also while it is paused), or, when none
        runs, as the next job. For what may act during a long command: STOP, GO, the
        camera and the view."""
        if not self.busy:
            self._jobs.put(("text", item) if isinstance(item, str) else ("call", item))
            return
        self._interrupts.put(item)
        self.call(lambda: None)  # if the running job ended meanwhile, the next one drains
    def wait_idle(self, timeout: float = 60.0) -> bool:
        """Wait until every queued job has run; False on timeout."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if self._jobs.unfinished_tasks == 0:
                return True
            time.sleep(0.02)
        return False

    @property
    def busy(self) -> bool:
        """Whether a job is queued or running."""
        return self._jobs.unfinished_tasks > 0

    def _work(self) -> None:
        while True:
            kind, payload = self._jobs.get()
            try:
                if kind == "stop":
                    return
                with self.lock:
                    was_empty = not any(s.n for s in self.session.systems.values())
                    ok = True
                    if kind == "text":
                        ok = self._run_text(payload)
                    else:
                        payload()
                    self._run_interrupts()
                    self.redraw()
                    self.panels.sync()
                    has = any(s.n for s in self.session.systems.values())
                    framing = kind == "text" and ok and _frames_scene(payload)
                    if has and (was_empty or framing):
                        self.fit_camera()
            except Exception as exc:  # a bug must not kill the worker: show it
                self._error(f"internal error: {type(exc).__name__}: {exc}")
            finally:
                self._jobs.task_done()

    def _run_text(self, text: str) -> bool:
        """Echo and run ``text`` (worker thread, lock held); errors go to the page."""
        self.console.log(f"> {text}")
        self._running_command = True
        try:
            self.session.run_string(text, file="<ui>")
            self._last_ok = True
            return True
        except SurfelsError as exc:
            self._last_ok = False
            self._error(str(exc))
            return False
        finally:
            self._running_command = False

    def _run_interrupts(self, live: str | None = None) -> None:
        """Run what ``interject`` queued (worker thread, lock held)."""
        ran = False
        while True:
            try:
                item = self._interrupts.get_nowait()
            except queue.Empty:
                break
            ran = True
            try:
                if isinstance(item, str):
                    self.session.execute(item)
                else:
                    item()
            except SurfelsError as exc:
                self._error(str(exc))
        if ran and live is not None:
            self.redraw(live=live)

    def _error(self, message: str) -> None:
        self.last_error = message
        self.console.log(f"error: {message}")
        self.panels.show_error(message)
        for client in self.server.get_clients().values():
            client.add_notification("Error", message, color="red", auto_close_seconds=10.0)

    def _set_progress(self, description: str, done: int, total: int, finished: bool = False) -> None:
        self.panels.progress(description, done, total, finished)

    # -------------------------------------------------------------- camera
    def _bounds(self) -> tuple[np.ndarray, float]:
        """(centre (3,), radius) of the sphere around every particle disc (10 when empty)."""
        pts = [s.positions for s in self.session.systems.values() if s.n]
        if not pts:
            return np.zeros(3), 10.0
        p = np.concatenate(pts)
        rad = float(max(s.radii.max() for s in self.session.systems.values() if s.n))
        lo, hi = p.min(axis=0), p.max(axis=0)
        return (lo + hi) / 2, float(max(np.linalg.norm(hi - lo) / 2 + rad, 2.0))

    def camera_pose(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Where the framing camera stands: (position, look_at, far plane); it looks at
        the scene's centre from above (+z) and a little in front, far enough that the
        scene's bounding sphere fills about two thirds of the narrower view angle."""
        center, radius = self._bounds()
        direction = np.array([0.0, -0.35, 1.0]) / np.linalg.norm([0.0, -0.35, 1.0])
        half = math.radians(self.fov_deg) / 2
        distance = radius / math.sin(half * 0.66)
        return center + direction * distance, center, float(max(1000.0, 4 * (distance + radius)))

    def fit_camera(self, client=None) -> None:
        """Frame the scene: every page's camera (or ``client``'s) and the camera a new or
        reloaded page starts with (viser's initial camera)."""
        position, look_at, far = self.camera_pose()
        init = self.server.initial_camera
        init.up = (0.0, 0.0, 1.0)
        init.position = tuple(position)
        init.look_at = tuple(look_at)
        init.far = far
        clients = [client] if client is not None else list(self.server.get_clients().values())
        for c in clients:
            if c.camera._state.update_timestamp == 0.0:
                continue  # it has not reported a camera yet: _on_connect frames it
            self._aim(c, position, look_at, far)
        self.fits += 1

    @staticmethod
    def _aim(client, position, look_at, far) -> None:
        cam = client.camera
        cam.up_direction = (0.0, 0.0, 1.0)
        cam.far = far
        # viser moves look_at along with position: position first, then look_at
        cam.position = tuple(position)
        cam.look_at = tuple(look_at)

    def _on_connect(self, client) -> None:
        """A new (or reloaded) page starts at the initial camera; once it has reported
        its own camera it is framed again, in case the scene changed meanwhile."""
        def later() -> None:
            end = time.monotonic() + 20.0
            while client.camera._state.update_timestamp == 0.0 and time.monotonic() < end:
                if self._closing:
                    return
                time.sleep(0.05)
            position, look_at, far = self.camera_pose()
            try:
                self._aim(client, position, look_at, far)
            except Exception:  # noqa: BLE001 - the page went away meanwhile
                pass
        threading.Thread(target=later, name="surfels-ui-frame", daemon=True).start()

    # --------------------------------------------------------------- mouse
    def _on_click(self, event, add: bool) -> None:
        origin, direction = np.array(event.ray_origin), np.array(event.ray_direction)
        self.call(lambda: self._click(origin, direction, add))

    def _click(self, origin: np.ndarray, direction: np.ndarray, add: bool) -> None:
        """A click: seed picking when it is on, else select the picked particle."""
        s = self.session
        self.last_ray = (origin, direction)
        if self.seed_step is not None:
            self._seed_click(origin, direction)
            return
        k, i = pick_in_systems(origin, direction, s.systems)
        if k < 0:
            if not add:
                self._run_text("HIGHLIGHT NONE")
            return
        system = s.systems[k]
        p = system.positions[i]
        # a sphere a quarter of the particle's radius around its (rounded) centre: that
        # one particle; more digits where rounding would pick none or another too
        r = _round(0.25 * float(system.radii[i]))
        for digits in (DIGITS, 9, 12, 17):
            d = np.linalg.norm(system.positions - _rounded(p, digits), axis=1)
            if d[i] < r and np.count_nonzero(d < r) == 1:
                break
        at = _vec(p, digits)
        lines = [] if k == s.focus else [f"FOCUS {k}"]
        if add:
            lines.append(f"SELECT_SPHERE {at} RADIUS {_fmt(r)}")
        else:
            lines.append(f"HIGHLIGHT {at} SIZE = {_fmt(r)}")
        self._run_text("\n".join(lines))

    # ---------------------------------------------------------- seed picks
    def start_seed_pick(self) -> None:
        """Morph > Pick seed pair: the next four clicks pick it (worker thread)."""
        try:
            self.session.morph_systems()
        except SurfelsError as exc:
            self._error(f"seed picking: {exc}")
            return
        self.seed_step = 0
        self._seed = []
        self.panels.seed_status("click a particle of the source (focused) system")

    def _seed_click(self, origin, direction) -> None:
        s = self.session
        src, dst = s.morph_systems()
        step = self.seed_step
        k = src if step < 2 else dst
        if step in (0, 2):
            kk, i = pick_in_systems(origin, direction, {k: s.systems[k]}, only=k)
            if kk < 0:
                self.panels.seed_status(f"missed: click a particle of system {k}")
                return
            self._seed.append(i)
            self._mark_seed(step, s.systems[k].positions[i])
            self.seed_step += 1
            self.panels.seed_status(f"particle {i} of system {k}: now click a point of its "
                                    "sweep line (in its tangent plane)")
            return
        i = self._seed[-1]
        p, n = s.systems[k].positions[i], s.systems[k].normals[i]
        q = ray_plane(origin, direction, p, n)
        if q is None or np.linalg.norm(q - p) < 1e-9:
            self.panels.seed_status("that ray misses the particle's plane: click beside it")
            return
        self._seed.append(q - p)
        self._mark_seed(step, q)
        if step == 1:
            self.seed_step = 2
            self.panels.seed_status(f"now click a particle of the destination system {dst}")
            return
        self.seed_step = None
        si, sv, di, dv = self._seed
        self.panels.seed_status(f"seed pair {si} -> {di} picked")
        self._run_text(f"CORRESPOND SEED {si} {di} SWEEP {_vec(sv)} {_vec(dv)}")

    def _mark_seed(self, step: int, point) -> None:
        self.server.scene.add_icosphere(f"/seeds/{step}", radius=0.3,
                                        color=(255, 40, 40) if step % 2 == 0 else (40, 40, 40),
                                        position=tuple(np.asarray(point, dtype=float)))

    # ------------------------------------------------------------- history
    def save_history(self, path) -> Path:
        """Write the session's history as a script (atomic, its folder created if need
        be); it replays to the same state."""
        from ..io.atomic import atomic_path

        path = self.session._resolve(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SurfelsError(f"{path.parent}: cannot create the folder "
                               f"({exc.strerror or exc})") from exc
        with atomic_path(path) as tmp:
            Path(tmp).write_text("\n".join(self.session.history) + "\n")
        return path

    # ------------------------------------------------------------ lifetime
    def close(self) -> None:
        """Stop the worker and the server."""
        self._closing = True
        self.session.paused = False
        self._jobs.put(("stop", None))
        self._worker.join(timeout=5)
        self.server.stop()

    def serve_forever(self) -> None:
        """Block until Ctrl-C."""
        try:
            while True:
                time.sleep(1.0)
        except KeyboardInterrupt:
            pass
        finally:
            self.close()
