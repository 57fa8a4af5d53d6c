"""How the web UI draws the scene: each system one batched mesh of discs (a 16-gon,
oriented by the normals, scaled by the radii) in its own or its system's colors, the
selection in yellow, and the triangulated surface when the Rendering folder asks for it.
``SceneView`` is the part of ``UIApp`` that pushes them to the page."""

from __future__ import annotations

import time

import numpy as np

from ..errors import SurfelsError
from ..system import ParticleSystem
from .choices import COLOR_MODES


# the page shows instance colors brightened (sRGB): these are dark on purpose
SYSTEM_COLORS = np.array([[10, 50, 200], [200, 40, 10], [20, 140, 30], [110, 20, 160],
                          [170, 120, 0], [0, 130, 140], [170, 10, 70], [80, 80, 80]],
                         dtype=np.uint8)
SELECTED_COLOR = np.array([255, 200, 0], dtype=np.uint8)


def display_colors(k: int, system: ParticleSystem, mode: str = "auto") -> np.ndarray:
    """(N, 3) uint8 instance colors of system ``k``'s discs, selection in yellow.

    The page shows instance colors sRGB-encoded (brightened), so own colors (sRGB, as in
    files and images) are handed over linearized: the page shows them as they are.
    """
    if mode not in COLOR_MODES:
        raise ValueError(f"color mode must be one of {', '.join(COLOR_MODES)}, got {mode!r}")
    if system.colors is not None and mode in ("auto", "own") or mode == "own":
        c = system.colors if system.colors is not None else np.full((system.n, 3), 0.5)
        lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
        colors = np.rint(lin * 255).astype(np.uint8)
    else:
        colors = np.empty((system.n, 3), dtype=np.uint8)
        colors[:] = SYSTEM_COLORS[(k - 1) % len(SYSTEM_COLORS)]
    colors[system.selected] = SELECTED_COLOR
    return colors


def disc_geometry(segments: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """A unit disc in the xy plane facing +z: ((segments+1, 3) vertices, (segments, 3) faces)."""
    a = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    v = np.zeros((segments + 1, 3), dtype=np.float32)
    v[1:, 0], v[1:, 1] = np.cos(a), np.sin(a)
    k = np.arange(segments)
    f = np.stack([np.zeros(segments, dtype=np.int64), 1 + k, 1 + (k + 1) % segments], axis=1)
    return v, f.astype(np.uint32)


def normals_to_wxyz(normals: np.ndarray) -> np.ndarray:
    """(N, 4) unit quaternions (w, x, y, z) turning +z onto each (N, 3) unit normal."""
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    # q = (1 + z.n, z x n) normalized: the half-way rotation; z x n = (-ny, nx, 0).
    q = np.stack([1.0 + n[:, 2], -n[:, 1], n[:, 0], np.zeros(len(n))], axis=1)
    norm = np.linalg.norm(q, axis=1)
    flip = norm < 1e-6                                        # n = -z: half turn about x
    q[flip] = (0.0, 1.0, 0.0, 0.0)
    norm[flip] = 1.0
    return (q / norm[:, None]).astype(np.float32)


class SceneView:
    """``UIApp``'s scene drawing (its server, session, handles and Rendering settings)."""

    def redraw(self, live: str | None = None) -> None:
        """Push every system (and the surface) to the page. Call with the lock held."""
        systems = dict(self.session.systems)
        if live == "morph":
            run = self.session.morph_run
            if run is not None:
                systems[run.source] = run.morph.frame()
        with self.server.atomic():
            for k in list(self._handles):
                if k not in systems or systems[k].n == 0:
                    self._handles.pop(k)[0].remove()
            for k, s in systems.items():
                if s.n:
                    self._draw_system(k, s)
            self._draw_surfaces(systems, live is not None)
        self.redraws += 1
        self.redraw_times.append(time.perf_counter())
        del self.redraw_times[:-2000]
        if live is None:
            self._place_drag_gizmo()

    def _draw_system(self, k: int, s: ParticleSystem) -> None:
        pos = np.ascontiguousarray(s.positions, dtype=np.float32)
        wxyz = normals_to_wxyz(s.normals)
        scales = np.ascontiguousarray(s.radii * 0.95, dtype=np.float32)
        colors = display_colors(k, s, self.color_mode)
        visible = self.show in ("particles", "all")
        old = self._handles.get(k)
        if old is not None and old[1] == s.n:
            h = old[0]
            h.batched_positions = pos
            h.batched_wxyzs = wxyz
            h.batched_scales = scales
            h.batched_colors = colors
            h.visible = visible
            return
        if old is not None:
            old[0].remove()
        v, f = disc_geometry()
        h = self.server.scene.add_batched_meshes_simple(
            f"/systems/{k}", v, f, batched_wxyzs=wxyz, batched_positions=pos,
            batched_scales=scales, batched_colors=colors, lod="off", side="double", material="toon3",
            cast_shadow=False, receive_shadow=False, visible=visible)
        self._handles[k] = (h, s.n)

    def _draw_surfaces(self, systems: dict, live: bool) -> None:
        want = self.show in ("surface", "all")
        for k in list(self._surfaces):
            if not want or k not in systems or systems[k].n < 3:
                self._surfaces.pop(k)[0].remove()
        if not want:
            return
        from ..mesh import triangulate
        from ..tools.knife import cut_sides

        now = time.perf_counter()
        for k, s in systems.items():
            if s.n < 3:
                continue
            old = self._surfaces.get(k)
            key = (id(s), s.version, s.n, self.wireframe)
            if old is not None and (old[1] == key or (live and now - old[2] < 0.5)):
                continue
            try:
                mesh = triangulate(s, apart=cut_sides(s))
            except SurfelsError as exc:
                self.console.log(f"surface of system {k}: {exc}")
                continue
            if old is not None:
                old[0].remove()
            color = tuple(int(c) for c in SYSTEM_COLORS[(k - 1) % len(SYSTEM_COLORS)])
            h = self.server.scene.add_mesh_simple(
                f"/surface/{k}", mesh.vertices.astype(np.float32), mesh.faces.astype(np.uint32),
                color=color, wireframe=self.wireframe, side="double",
                flat_shading=False)
            self._surfaces[k] = (h, key, now)

    def set_show(self, show: str, wireframe: bool | None = None,
                 colors: str | None = None) -> None:
        """Rendering: show "particles", "surface" or "all"; the surface as wireframe or
        shaded; the discs' ``colors`` (``COLOR_MODES``)."""
        if show not in ("particles", "surface", "all"):
            raise ValueError(f"show must be particles, surface or all, got {show!r}")
        if colors is not None and colors not in COLOR_MODES:
            raise ValueError(f"colors must be one of {', '.join(COLOR_MODES)}, got {colors!r}")
        self.show = show
        if wireframe is not None:
            self.wireframe = bool(wireframe)
        if colors is not None:
            self.color_mode = colors
        if not self._running_command:  # during one, its next live frame shows it
            with self.lock:
                self.redraw()
