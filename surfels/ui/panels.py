"""The menus of the web UI as GUI folders (thesis §6.1.1), each action a script line.

File, Edit, Tools, Properties, Rendering, Camera, Morph and the Console. A button or
input never changes the session itself: it sends script text to ``UIApp.submit`` (or
a tool move / seed pick to the worker), so the console echoes it and the history can
replay it. Values the server pushes back into inputs (``Panels.sync``) arrive with
``event.client is None`` and are ignored by the callbacks.
"""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING

from ..params import Params
from .choices import COLOR_MODES, TOOLS, _fmt

if TYPE_CHECKING:  # pragma: no cover
    from .app import UIApp

__all__ = ["EPS_LABEL", "Panels", "build_panels", "quote_path", "settle_default"]

WEIGHTS = {"c_lj": "LJ weight (c_lj)", "c_p": "co-planarity weight (c_p)",
           "c_n": "co-normality weight (c_n)", "c_c": "co-circularity weight (c_c)",
           "damping": "damping", "dt": "step size (dt)"}
MODES = ("MOPS_OFF", "MOPS_MACRO", "MOPS_MICRO", "MOPS_BOTH")
EPS_LABEL = "Morph ε"


def quote_path(path: str) -> str:
    """A file name as a script string (ValueError if it holds a double quote or is empty)."""
    p = str(path).strip()
    if not p:
        raise ValueError("type a file name first")
    if '"' in p or "\n" in p:
        raise ValueError(f"a file name may not contain a double quote or a newline: {p!r}")
    return f'"{p}"'


def settle_default() -> int:
    """Settling steps of a sampled volume when none are given: ``sample_volume``'s own
    default, the one the CLI's ``surfels sample --iterations`` uses too."""
    from ..volume import sample_volume

    return int(inspect.signature(sample_volume).parameters["iterations"].default)



def _user(event) -> bool:
    """Whether a GUI event came from the page (not from the server setting the value)."""
    return getattr(event, "client", None) is not None


class Panels:
    """The GUI handles; built by ``build_panels``."""

    def __init__(self, app: "UIApp"):
        self.app = app
        gui = app.server.gui
        self.status = gui.add_markdown("**surfels** — no particles yet")
        self.error = gui.add_markdown("")
        self._build_file(gui)
        self._build_edit(gui)
        self._build_tools(gui)
        self._build_properties(gui)
        self._build_rendering(gui)
        self._build_morph(gui)
        with gui.add_folder("Console"):
            app.console.build(gui, app.submit)

    # ---------------------------------------------------------------- File
    def _path_command(self, template: str, output: bool = False) -> None:
        try:
            q = quote_path(self.path.value)
        except ValueError as exc:
            self.app._error(str(exc))
            return
        if output:
            self._make_folder(self.path.value)
        self.app.submit(template.format(path=q))

    def _make_folder(self, path: str) -> None:
        """Create the folder an output path names (relative paths: the session's folder)."""
        folder = self.app.session._resolve(str(path).strip()).parent
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            self.app._error(f"cannot create the folder {folder}: {exc.strerror or exc}")

    def _build_file(self, gui) -> None:
        app = self.app
        with gui.add_folder("File", expand_by_default=True):
            self.path = gui.add_text("Path", initial_value="", hint="a PLY, mesh, volume or script file")
            b_open = gui.add_button("Open")
            b_save = gui.add_button("Save")
            self.vol_size = gui.add_number("Volume particle size", 1.0, min=1e-6, step=0.1)
            self.vol_iters = gui.add_number("Volume settle steps", settle_default(), min=0, step=1)
            b_vol = gui.add_button("Sample volume")
            b_script = gui.add_button("Run script")
            b_hist = gui.add_button("Save history")
        b_open.on_click(lambda e: self._path_command("LOAD {path}"))
        b_save.on_click(lambda e: self._path_command("SAVE {path}", output=True))
        b_script.on_click(lambda e: self._path_command("SCRIPT {path}"))
        b_vol.on_click(lambda e: self._path_command(
            "VOLUME {path} s=" + _fmt(self.vol_size.value) + f" 0 0 {int(self.vol_iters.value)}"))

        def save_history(_e) -> None:
            def job() -> None:
                try:
                    quote_path(self.path.value)
                    out = app.save_history(self.path.value)
                except (ValueError, Exception) as exc:  # noqa: BLE001 - shown in the page
                    app._error(f"Save history: {exc}")
                    return
                app.console.log(f"history: {len(app.session.history)} commands -> {out}")
            app.call(job)

        b_hist.on_click(save_history)

    # ---------------------------------------------------------------- Edit
    def _build_edit(self, gui) -> None:
        app = self.app
        with gui.add_folder("Edit", expand_by_default=True):
            self.size = gui.add_number("Particle size", 1.0, min=1e-6, step=0.1)
            b_default = gui.add_button("Default surface")
            self.focus = gui.add_number("Focus system", 1, min=1, step=1)
            b_heat = gui.add_button("Heat selected")
            b_cool = gui.add_button("Cool selected")
            b_delete = gui.add_button("Delete selected")
            b_unorient = gui.add_button("Unorient selected")
            b_all = gui.add_button("Select all")
            b_none = gui.add_button("Select none")
            self.grow = gui.add_checkbox("Interpolation: grow", app.session.grow)
            self.stretch = gui.add_checkbox("Interpolation: stretch", app.session.stretch)
            self.dynamics = gui.add_checkbox("Dynamics", app.session.dynamics)
            self.iters = gui.add_number("Animate steps", 50, min=1, step=1)
            b_anim = gui.add_button("Animate")
        b_default.on_click(lambda e: app.submit(f"DEFAULT s={_fmt(self.size.value)}"))
        b_heat.on_click(lambda e: app.submit("HEAT"))
        b_cool.on_click(lambda e: app.submit("COOL"))
        b_delete.on_click(lambda e: app.submit("PARTICLE DELETE"))
        b_unorient.on_click(lambda e: app.submit("UNORIENT"))
        b_all.on_click(lambda e: app.submit("HIGHLIGHT ALL"))
        b_none.on_click(lambda e: app.submit("HIGHLIGHT NONE"))
        b_anim.on_click(lambda e: app.submit(f"ANIMATE {int(self.iters.value)}"))
        onoff = lambda v: "MOPS_ON" if v else "MOPS_OFF"  # noqa: E731
        self.grow.on_update(lambda e: _user(e) and app.submit(
            f"INTERPOLATION GROW {onoff(self.grow.value)}"))
        self.stretch.on_update(lambda e: _user(e) and app.submit(
            f"INTERPOLATION STRETCH {onoff(self.stretch.value)}"))
        self.dynamics.on_update(lambda e: _user(e) and app.submit(
            f"DYNAMICS {onoff(self.dynamics.value)}"))
        self.focus.on_update(lambda e: _user(e) and app.submit(f"FOCUS {int(self.focus.value)}"))

    # --------------------------------------------------------------- Tools
    def _build_tools(self, gui) -> None:
        app = self.app
        with gui.add_folder("Tools", expand_by_default=True):
            self.tool = gui.add_dropdown("Tool", TOOLS, initial_value="none")
            self.radius = gui.add_number("Tool radius", app.tool_radius, min=1e-3, step=0.1)
            self.grow_size = gui.add_number("Grow size", app.tool_grow_size, min=1e-3, step=0.1)
            self.spu = gui.add_number("Steps per unit moved", app.tool_steps_per_unit, min=0.1, step=1)
            self.tool_pos = gui.add_vector3("Tool position", (0.0, 0.0, 0.0), step=0.1)
            b_release = gui.add_button("Release clamp")
            self.gain = gui.add_number("Drag force per unit", app.drag_gain, min=0.0, step=0.1)
        self.tool.on_update(lambda e: _user(e) and app.call(lambda: app.set_tool(str(self.tool.value))))

        def radius(e) -> None:
            if _user(e):
                app.call(lambda: app.set_tool_radius(float(self.radius.value)))

        self.radius.on_update(radius)
        self.grow_size.on_update(lambda e: setattr(app, "tool_grow_size", float(self.grow_size.value)))
        self.spu.on_update(lambda e: setattr(app, "tool_steps_per_unit", float(self.spu.value)))
        self.gain.on_update(lambda e: setattr(app, "drag_gain", float(self.gain.value)))
        self.tool_pos.on_update(lambda e: _user(e) and app.move_tool(self.tool_pos.value))
        b_release.on_click(lambda e: app.submit("RELEASE"))

    def tool_position(self, pos) -> None:
        """Show where the tool is (server-side update; ignored by the callback)."""
        self.tool_pos.value = tuple(float(c) for c in pos)

    # ---------------------------------------------------------- Properties
    def _build_properties(self, gui) -> None:
        app = self.app
        p = app.session.params
        self.weights = {}
        with gui.add_folder("Properties", expand_by_default=False):
            for name, label in WEIGHTS.items():
                h = gui.add_number(label, float(getattr(p, name)), step=0.01)
                self.weights[name] = h
                h.on_update(lambda e, n=name, h=h: _user(e) and app.submit(
                    f"PHYSICS {n} = {_fmt(h.value)}"))
            self.count = gui.add_markdown("particles: 0")

    # ----------------------------------------------------- Rendering/Camera
    def _build_rendering(self, gui) -> None:
        app = self.app
        with gui.add_folder("Rendering", expand_by_default=False):
            self.show = gui.add_dropdown("Show", ("particles", "surface", "all"), initial_value="particles")
            self.style = gui.add_dropdown("Surface", ("shaded", "wireframe"), initial_value="shaded")
            self.colors = gui.add_dropdown("Colors", COLOR_MODES, initial_value="auto")
        with gui.add_folder("Camera", expand_by_default=True):
            b_reset = gui.add_button("Reset camera")

        def rendering(e) -> None:  # acts at once, also during a long command
            if _user(e):
                app.interject(lambda: app.set_show(str(self.show.value),
                                                   self.style.value == "wireframe",
                                                   str(self.colors.value)))

        self.show.on_update(rendering)
        self.style.on_update(rendering)
        self.colors.on_update(rendering)

        def reset(_e) -> None:
            app.submit("CAMERA RESET")
            app.interject(app.fit_camera)

        b_reset.on_click(reset)

    # --------------------------------------------------------------- Morph
    def _build_morph(self, gui) -> None:
        app = self.app
        with gui.add_folder("Morph", expand_by_default=True):
            self.mode = gui.add_dropdown("Mode", MODES, initial_value=app.session.morph_mode.value)
            self.submode = gui.add_dropdown("Macro submode", ("EIGEN", "RIGID"),
                                            initial_value=app.session.macro_submode.value)
            self.eps = gui.add_number(EPS_LABEL, float(app.session.morph_epsilon), min=1e-4,
                                      max=1.0, step=0.005,
                                      hint="the morph's eps (thesis 4.2.4): CORRESPOND EPS")
            b_seed = gui.add_button("Pick seed pair")
            self.seed_info = gui.add_markdown("")
            b_corr = gui.add_button("Compute correspondence")
            self.morph_iters = gui.add_number("Morph steps", 100, min=1, step=1)
            self.frames = gui.add_text("Frame output", initial_value="",
                                       hint="base path: run to the end writing base_NNNN.ply")
            self.every = gui.add_number("Frame every", 10, min=1, step=1)
            b_run = gui.add_button("Run morph")
            b_stop = gui.add_button("STOP")
            b_go = gui.add_button("GO")
            self.paused = gui.add_markdown("**paused** (GO resumes)", visible=False)
            self.bar = gui.add_progress_bar(0.0, visible=False)
            self.bar_text = gui.add_markdown("")
        self.mode.on_update(lambda e: _user(e) and app.submit(f"CORRESPOND {self.mode.value}"))
        self.submode.on_update(lambda e: _user(e) and app.submit(
            f"CORRESPOND PARAMETERS MOPS_MACRO {self.submode.value}"))
        self.eps.on_update(lambda e: _user(e) and app.submit(
            f"CORRESPOND EPS {_fmt(self.eps.value)}"))
        b_seed.on_click(lambda e: app.call(app.start_seed_pick))
        b_corr.on_click(lambda e: app.submit("COMPUTE CORRESPONDENCE"))

        def run(_e) -> None:
            base = str(self.frames.value).strip()
            if base:
                try:
                    q = quote_path(base)
                except ValueError as exc:
                    app._error(str(exc))
                    return
                app.submit(f"MORPH {q} {int(self.every.value)}")   # it creates the folder
            else:
                app.submit(f"MORPH {int(self.morph_iters.value)}")

        b_run.on_click(run)
        b_stop.on_click(lambda e: app.submit("STOP"))
        b_go.on_click(lambda e: app.submit("GO"))

    def show_paused(self, paused: bool) -> None:
        """Show (or hide) the paused state of STOP."""
        if self.paused.visible != bool(paused):
            self.paused.visible = bool(paused)

    def seed_status(self, text: str) -> None:
        """Where seed picking stands."""
        self.seed_info.content = text

    def progress(self, description: str, done: int, total: int, finished: bool = False) -> None:
        """Show a long command's progress."""
        self.bar.visible = not finished
        self.bar.value = 100.0 * done / total if total else 100.0
        self.bar_text.content = "" if finished else f"{description}: {done} / {total}"

    # ----------------------------------------------------------------- sync
    def show_error(self, message: str) -> None:
        """Show the last error in the page (cleared by the next successful command)."""
        self.error.content = f"**Error:** {message}"

    def sync(self) -> None:
        """Put the session's state into the inputs and the status lines (lock held)."""
        s = self.app.session
        counts = {k: v.n for k, v in sorted(s.systems.items())}
        sel = {k: int(v.selected.sum()) for k, v in sorted(s.systems.items())}
        parts = [f"system {k}{' (focus)' if k == s.focus else ''}: {n} particles, {sel[k]} selected"
                 for k, n in counts.items()]
        self.status.content = "**surfels** — " + ("; ".join(parts) if parts else "no particles yet")
        self.show_paused(s.paused)
        self.count.content = f"particles: {s.particle_count()} (focused system {s.focus})"
        if self.app._last_ok:
            self.error.content = ""
        p: Params = s.params
        for name, h in self.weights.items():
            if float(h.value) != float(getattr(p, name)):
                h.value = float(getattr(p, name))
        for h, v in ((self.grow, s.grow), (self.stretch, s.stretch), (self.dynamics, s.dynamics)):
            if bool(h.value) != bool(v):
                h.value = bool(v)
        if int(self.focus.value) != s.focus:
            self.focus.value = s.focus
        if self.mode.value != s.morph_mode.value:
            self.mode.value = s.morph_mode.value
        if self.submode.value != s.macro_submode.value:
            self.submode.value = s.macro_submode.value
        if float(self.eps.value) != float(s.morph_epsilon):
            self.eps.value = float(s.morph_epsilon)


def build_panels(app: "UIApp") -> Panels:
    """Add every folder to ``app.server.gui``."""
    return Panels(app)

