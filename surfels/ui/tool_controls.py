"""The web UI's Tools menu: a sphere tool, clamp or knife on a gizmo, and the drag gizmo
on the selection; each move becomes a script command (PUSH_SPHERE, CUT, DRAG, ...) run in
the worker. ``ToolControls`` is that part of ``UIApp``."""

from __future__ import annotations

import math

import numpy as np

from .choices import DIGITS, SPHERE_TOOLS, TOOLS, _fmt, _round


def _vec(v, digits: int = DIGITS) -> str:
    return " ".join(_fmt(c, digits) for c in np.asarray(v, dtype=np.float64).reshape(3))


def _rounded(v, digits: int = DIGITS) -> np.ndarray:
    """(3,) ``v`` as the commands write it (what a replayed history sees)."""
    return np.array([_round(c, digits) for c in np.asarray(v, dtype=np.float64).reshape(3)])


class ToolControls:
    """``UIApp``'s tools (its server, session, lock and worker)."""

    def set_tool(self, tool: str) -> None:
        """Tools menu: none, push sphere, select sphere, grow sphere, clamp, knife."""
        if tool not in TOOLS:
            raise ValueError(f"tool must be one of {TOOLS}, got {tool!r}")
        with self.lock:
            if self.tool == "clamp" and tool != "clamp":
                self._run_text("RELEASE")
            self.tool = tool
            for h in (self._sphere, self._gizmo):
                if h is not None:
                    h.remove()
            self._sphere = self._gizmo = None
            if tool == "none":
                self._place_drag_gizmo()
                return
            center, extent = self._bounds()
            s = self.session.systems.get(self.session.focus)
            up = np.array([0.0, 0.0, 1.0])
            if s is not None and s.n:
                m = s.normals.mean(axis=0)
                up = m / np.linalg.norm(m) if np.linalg.norm(m) > 0.5 else up
                center = s.positions.mean(axis=0)
                extent = float(np.ptp(s.positions @ up)) / 2
            r = self.tool_radius
            start = center if tool == "knife" else center + up * (extent + r + 1.0)
            self.tool_pos = _rounded(start)
            self._gizmo = self.server.scene.add_transform_controls(
                "/tool/gizmo", scale=max(2.0, r), disable_rotations=True,
                position=tuple(self.tool_pos))
            if tool in SPHERE_TOOLS:
                self._sphere = self.server.scene.add_icosphere(
                    "/tool/gizmo/sphere", radius=r, color=(250, 120, 120), opacity=0.35,
                    subdivisions=3)
            self._gizmo.on_update(lambda e: self.move_tool(self._gizmo.position, from_gizmo=True))
            self._place_drag_gizmo()
            self.panels.tool_position(self.tool_pos)

    def move_tool(self, to, from_gizmo: bool = False) -> None:
        """Move the active tool to ``to``; it acts along the way (coalesced, in the worker)."""
        to = np.asarray(to, dtype=np.float64).reshape(3)
        self._tool_target = to
        if not from_gizmo and self._gizmo is not None:
            self._gizmo.position = tuple(to)
        if not self._tool_pending:
            self._tool_pending = True
            self.call(self._tool_step)

    def _tool_step(self) -> None:
        self._tool_pending = False
        to, a = self._tool_target, self.tool_pos
        if to is None or self.tool == "none" or np.linalg.norm(to - a) < 1e-9:
            return
        dist = float(np.linalg.norm(to - a))
        steps = max(1, int(math.ceil(self.tool_steps_per_unit * dist)))
        r = _fmt(self.tool_radius)
        text = {
            "push sphere": f"PUSH_SPHERE {_vec(a)} RADIUS {r} TO {_vec(to)} STEPS {steps}",
            "grow sphere": f"GROW_SPHERE {_vec(a)} RADIUS {r} TO {_vec(to)} STEPS {steps} "
                           f"s={_fmt(self.tool_grow_size)}",
            "select sphere": f"SELECT_SPHERE {_vec(a)} RADIUS {r} TO {_vec(to)} STEPS {steps}",
            "clamp": f"RELEASE\nCLAMP {_vec(a)} RADIUS {r} TO {_vec(to)} STEPS {steps}",
            "knife": f"CUT {_vec(a)} TO {_vec(to)}",
        }[self.tool]
        self._run_text(text)
        self.tool_pos = _rounded(to)
        self.panels.tool_position(self.tool_pos)

    def set_tool_radius(self, r: float) -> None:
        """Tools > radius of the sphere tools."""
        self.tool_radius = float(r)
        if self._sphere is not None:
            self.set_tool(self.tool)

    # drag the selection: a gizmo at the selection's centroid; moving it pushes
    def _place_drag_gizmo(self) -> None:
        s = self.session.systems.get(self.session.focus)
        has = s is not None and s.n and s.selected.any() and self.tool == "none"
        if not has:
            if self._drag_gizmo is not None:
                self._drag_gizmo.remove()
                self._drag_gizmo = None
            return
        c = s.positions[s.selected].mean(axis=0)
        self._drag_anchor = c
        if self._drag_gizmo is None:
            self._drag_gizmo = self.server.scene.add_transform_controls(
                "/drag", scale=1.5, disable_rotations=True, position=tuple(c))
            self._drag_gizmo.on_update(lambda e: self.drag_to(self._drag_gizmo.position))
        else:
            self._drag_gizmo.position = tuple(c)

    def drag_to(self, to) -> None:
        """The mouse drags the selection toward ``to``: DRAG with a force gain x offset."""
        self._drag_target = np.asarray(to, dtype=np.float64).reshape(3)
        if not self._drag_pending:
            self._drag_pending = True
            self.call(self._drag_step)

    def _drag_step(self) -> None:
        self._drag_pending = False
        if self._drag_target is None or self._drag_anchor is None:
            return
        f = (self._drag_target - self._drag_anchor) * self.drag_gain
        if np.linalg.norm(f) < 1e-9:
            return
        self._run_text(f"DRAG {_vec(f)} STEPS {int(self.drag_steps)}")
