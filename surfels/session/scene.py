"""The scene commands of a ``Session`` (``SceneCommands``): making, editing, turning and
selecting particles, ANIMATE, the focus, the morph and interpolation settings and the
physics constants, one method per script command (README "Script language"). LOAD and
SAVE sit with the file-format table in ``surfels.session``."""

from __future__ import annotations

import math
from enum import Enum

import numpy as np

from ..errors import ValidationError
from ..params import Params
from ..physics.neighbors import MAX_SIZE_RATIO
from ..system import COORDINATE_LIMIT, SIZE_RANGE, ParticleSystem


class MorphMode(str, Enum):
    """What the morph does (CORRESPOND MOPS_*; thesis Appendix A 4a-4d)."""

    OFF = "MOPS_OFF"
    MACRO = "MOPS_MACRO"
    MICRO = "MOPS_MICRO"
    BOTH = "MOPS_BOTH"


class MacroSubmode(str, Enum):
    """How the macro morph aligns (CORRESPOND PARAMETERS MOPS_MACRO; 4e). EIGEN is 1, RIGID 0."""

    EIGEN = "EIGEN"
    RIGID = "RIGID"


DEFAULT_MORPH_EPSILON = 0.03
"""eps of thesis §4.2.4 (``surfels.morph.params.MorphParams.epsilon``)."""
_PARAMS_MEMO: dict[tuple, Params] = {}
"""(params, sorted changes) -> the validated Params of ``Session.set_params``."""


class SceneCommands:
    """The script commands of ``Session`` that change the scene and its settings."""

    def _check_count(self, n: float, what: str) -> None:
        if n > self.max_particles:
            raise ValidationError(
                f"{what} would make about {n:.3g} particles, more than max_particles = "
                f"{self.max_particles:,}; use larger particles or raise Session.max_particles")

    def add_particles(self, new: ParticleSystem) -> np.ndarray:
        """Append ``new`` to the focused system (created if needed).

        An empty system takes ``new``'s scale; otherwise ``new`` is converted to the
        system's model units (world = model x scale).

        Args:
            new: the particles to add (not modified).

        Returns:
            (K,) indices of the added particles in the focused system.
        """
        if not (np.all(np.isfinite(new.positions)) and np.all(np.isfinite(new.normals))):
            raise ValidationError("the new particles have non-finite positions or normals "
                                  "(is the particle size far too large for the shape?)")
        if new.n:
            s = self.systems.get(self.focus)
            factor = new.scale / s.scale if s is not None and s.n else 1.0
            lo, hi = float(new.sizes.min()) * factor, float(new.sizes.max()) * factor
            if s is not None and s.n:
                have = s.size_range()  # kept by extend; sizes edited in place may make it
                if max(hi, have[1]) > MAX_SIZE_RATIO * min(lo, have[0]):  # stale: recount
                    s._size_bounds = None
                    have = s.size_range()
                lo, hi = min(lo, have[0]), max(hi, have[1])
            if hi > MAX_SIZE_RATIO * lo:
                raise ValidationError(
                    f"system {self.focus} would hold sizes from {lo:.3g} to {hi:.3g}, a ratio of "
                    f"{hi / lo:.3g}; the physics handles at most {MAX_SIZE_RATIO:g}")
        return self.system.extend(new)

    def default_surface(self, size: float = 1.0) -> np.ndarray:
        """DEFAULT s=: add the thesis' flat 10 x 10 sheet of ``size`` particles at the origin.

        Returns:
            Indices of the new particles in the focused system.
        """
        from ..shapes import plane

        _check_shape_numbers("DEFAULT", size)
        return self.add_particles(plane(10, 10, size, params=self.params))

    def make_sphere(self, radius: float, size: float = 1.0, center=(0.0, 0.0, 0.0)) -> np.ndarray:
        """MAKE_SPHERE: add a sphere of ``radius`` covered by ``size`` particles."""
        from ..shapes import rest_spacing, sphere

        _check_shape_numbers("MAKE_SPHERE", size, radius=radius)
        if np.isfinite(radius) and np.isfinite(size) and size > 0:
            a = rest_spacing(size, self.params)
            self._check_count(4 * np.pi * radius ** 2 / (np.sqrt(3) / 2 * a * a), "MAKE_SPHERE")
        return self.add_particles(sphere(radius, size, center, params=self.params))

    def make_torus(self, major: float, minor: float, size: float = 1.0,
                   center=(0.0, 0.0, 0.0)) -> np.ndarray:
        """MAKE_TORUS: add a torus about the z axis (tube ``minor`` around circle ``major``)."""
        from ..shapes import rest_spacing, torus

        _check_shape_numbers("MAKE_TORUS", size, major=major, minor=minor)
        if all(np.isfinite(v) for v in (major, minor, size)) and size > 0:
            a = rest_spacing(size, self.params)
            rings = max(3.0, 2 * np.pi * abs(minor) / (np.sqrt(3) / 2 * a))
            self._check_count(rings * 2 * np.pi * (abs(major) + abs(minor)) / a, "MAKE_TORUS")
        return self.add_particles(torus(major, minor, size, center, params=self.params))

    def add_particle(self, position, normal=None, size: float = 1.0) -> int:
        """PARTICLE: add one particle; without a normal it copies the nearest particle's.

        Returns:
            Index of the new particle in the focused system.
        """
        index = self._append_particle(position, normal, size)
        if index is not None:
            return index
        from ..shapes import particle
        from ..system import check_coordinates

        pos = np.asarray(position, dtype=np.float64).reshape(-1)
        if pos.shape == (3,) and np.all(np.isfinite(pos)):
            check_coordinates("PARTICLE position", pos.reshape(1, 3))
        if normal is None:
            s = self.systems.get(self.focus)
            if s is not None and s.n and pos.shape == (3,) and np.all(np.isfinite(pos)):
                nearest = int(np.argmin(np.sum((s.positions - pos) ** 2, axis=1)))
                normal = s.normals[nearest]
            else:
                normal = (0.0, 0.0, 1.0)
        return int(self.add_particles(particle(pos, normal, size))[0])

    def _append_particle(self, position, normal, size) -> int | None:
        """``add_particle`` in O(1) without numpy checks, for its common case: three
        Python numbers, a normal of three or None, a size, added to a non-empty focused
        system at scale 1, all within the limits; None otherwise (the general path then
        adds the particle or words the error)."""
        s = self.systems.get(self.focus)
        if s is None or s.n == 0 or s.scale != 1.0 or not _three_numbers(position) \
                or not (normal is None or _three_numbers(normal)) or type(size) not in (float, int):
            return None
        pos = tuple(map(float, position))
        size = float(size)
        if not (all(abs(v) <= COORDINATE_LIMIT for v in pos) and SIZE_RANGE[0] <= size <= SIZE_RANGE[1]):
            return None  # a non-finite value fails these comparisons too
        lo, hi = s.size_range()
        if max(size, hi) > MAX_SIZE_RATIO * min(size, lo):
            return None
        if normal is None:
            nearest = int(np.argmin(np.sum((s.positions - pos) ** 2, axis=1)))
            normal = s.normals[nearest].tolist()
        nx, ny, nz = map(float, normal)
        if not (abs(nx) <= 1e150 and abs(ny) <= 1e150 and abs(nz) <= 1e150):
            return None  # huge or non-finite: the general path
        norm = math.sqrt(nx * nx + ny * ny + nz * nz)  # as normalize_rows, bit for bit
        if norm < 1e-12:
            return None
        if abs(norm - 1.0) <= 1e-6:
            norm = 1.0
        return s.append_one(pos, (nx / norm, ny / norm, nz / norm), size)

    def particle_count(self) -> int:
        """PARTICLE NUMBER: particles in the focused system (0 if it does not exist)."""
        s = self.systems.get(self.focus)
        return 0 if s is None else s.n

    def delete_selected(self) -> int:
        """PARTICLE DELETE: delete the focused system's highlighted particles.

        Returns:
            How many were deleted.
        """
        from ..edit import delete_selection

        s = self.systems.get(self.focus)
        if s is None or not s.selected.any():
            return 0
        return delete_selection(self.simulation())

    def focus_system(self, k: int) -> None:
        """FOCUS k: focus system k, creating it empty if it does not exist."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValidationError(f"systems are numbered from 1, got {k!r}")
        self._ensure(int(k))
        self.focus = int(k)

    def animate(self, iterations: int) -> None:
        """ANIMATE n: take n physics steps on every system (each in its own Simulation).

        The INTERPOLATION GROW / STRETCH toggles act during these steps (thesis §5.6).
        """
        from ..growth import Interpolation, sync_interpolation

        def interpolation_present(sim):
            return any(isinstance(h, Interpolation) for h in sim.hooks)

        if isinstance(iterations, bool) or not isinstance(iterations, (int, np.integer)) \
                or iterations < 0:
            raise ValidationError(f"ANIMATE needs a whole number >= 0, got {iterations!r}")
        keys = [k for k, s in sorted(self.systems.items()) if s.n]
        total = int(iterations) * len(keys)
        with self.progress("ANIMATE", total) as bar:
            for j, k in enumerate(keys):
                done = j * int(iterations)
                sim = self.simulation(k)
                if self.grow or self.stretch or interpolation_present(sim):
                    sync_interpolation(sim, self.grow, self.stretch)
                sim.step(int(iterations), every=self.report_every,
                         callback=lambda d, _n, base=done: bar.update(base + d))

    def set_dynamics(self, on: bool) -> None:
        """DYNAMICS MOPS_ON / MOPS_OFF: turn the particle physics on or off."""
        self.dynamics = bool(on)
        for sim in self.simulations.values():
            sim.dynamics = self.dynamics

    def rotate(self, axis, angle_deg: float, center=None) -> None:
        """ROTATE AXIS: turn the focused system by ``angle_deg`` about ``axis`` through ``center``.

        Args:
            axis: (3,) axis direction.
            angle_deg: degrees, right-handed.
            center: (3,) point on the axis (default the origin).
        """
        from ..system import rotation_matrix

        rot = rotation_matrix(axis, angle_deg)
        c = np.zeros(3) if center is None else np.asarray(center, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(c)):
            raise ValidationError("rotation center must be finite")
        s = self.systems.get(self.focus)
        if s is not None and s.n:
            s.apply_rotation(rot, c)

    def highlight(self, point, radius: float) -> int:
        """HIGHLIGHT x y z SIZE = r: select the focused system's particles within r of point.

        Returns:
            How many particles are selected.
        """
        p = np.asarray(point, dtype=np.float64).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise ValidationError(f"HIGHLIGHT point must be three finite numbers, got {point!r}")
        from ..system import check_coordinates

        check_coordinates("HIGHLIGHT point", p.reshape(1, 3))
        if not np.isfinite(radius) or radius < 0:
            raise ValidationError(f"HIGHLIGHT size must be finite and >= 0, got {radius}")
        s = self.systems.get(self.focus)
        if s is None:
            return 0
        s.selected = np.sum((s.positions - p) ** 2, axis=1) <= radius * radius
        return int(s.selected.sum())

    def select_all(self) -> None:
        """HIGHLIGHT ALL: select every particle of the focused system."""
        s = self.systems.get(self.focus)
        if s is not None:
            s.selected = np.ones(s.n, dtype=bool)  # a new array: see COPY_FREE

    def select_none(self) -> None:
        """HIGHLIGHT NONE: clear the focused system's selection."""
        s = self.systems.get(self.focus)
        if s is not None:
            s.selected = np.zeros(s.n, dtype=bool)

    def set_interpolation(self, heuristic: str, on: bool) -> None:
        """INTERPOLATION GROW|STRETCH MOPS_ON|MOPS_OFF: the gap-filling heuristics (thesis 5.6)."""
        h = str(heuristic).upper()
        if h not in ("GROW", "STRETCH"):
            raise ValidationError(f"interpolation heuristic must be GROW or STRETCH, got {heuristic!r}")
        setattr(self, h.lower(), bool(on))

    def set_morph_mode(self, mode) -> None:
        """CORRESPOND MOPS_OFF|MOPS_MACRO|MOPS_MICRO|MOPS_BOTH."""
        try:
            self.morph_mode = MorphMode(str(getattr(mode, "value", mode)).upper())
        except ValueError:
            raise ValidationError(f"morph mode must be one of "
                                  f"{', '.join(m.value for m in MorphMode)}, got {mode!r}") from None

    def set_macro_submode(self, submode) -> None:
        """CORRESPOND PARAMETERS MOPS_MACRO EIGEN|RIGID (1|0)."""
        value = str(getattr(submode, "value", submode)).upper()
        value = {"1": "EIGEN", "0": "RIGID"}.get(value, value)
        try:
            self.macro_submode = MacroSubmode(value)
        except ValueError:
            raise ValidationError(f"macro submode must be EIGEN (1) or RIGID (0), got {submode!r}") from None

    def set_morph_epsilon(self, epsilon: float) -> None:
        """CORRESPOND EPS e: the morph's eps (thesis §4.2.4); a morph in progress takes it
        at its next MORPH, a new one starts with it.

        Args:
            epsilon: fraction of the remaining difference a pair moves per iteration,
                finite, in (0, 1].
        """
        try:
            e = float(epsilon)
        except (TypeError, ValueError):
            raise ValidationError(f"the morph's eps must be a number, got {epsilon!r}") from None
        if isinstance(epsilon, bool) or not np.isfinite(e) or not 0 < e <= 1:
            raise ValidationError(f"the morph's eps must be a finite number in (0, 1] "
                                  f"(thesis default {DEFAULT_MORPH_EPSILON}), got {epsilon!r}")
        self.morph_epsilon = e

    def set_morph_target(self, k: int) -> None:
        """CORRESPOND TARGET k: system k is the destination of MORPH (it must exist)."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
            raise ValidationError(f"systems are numbered from 1, got {k!r}")
        if k not in self.systems:
            raise ValidationError(f"system {k} does not exist; existing: "
                                  f"{', '.join(map(str, sorted(self.systems))) or 'none'}")
        self.morph_target = int(k)

    def morph_systems(self) -> tuple[int, int]:
        """(source, destination) numbers for MORPH, COMPUTE CORRESPONDENCE and CORRESPOND
        SEED (and the web UI's Morph panel): the one place the rule is written.

        The source is the focused system; the destination is ``morph_target``
        (CORRESPOND TARGET k) or else the one other non-empty system.

        Raises:
            ValidationError: the source or the named destination is empty, or no
                destination can be told apart.
        """
        src = self.focus
        if src not in self.systems or self.systems[src].n == 0:
            raise ValidationError(f"the focused system {src} has no particles to morph")
        if self.morph_target is not None:
            if self.morph_target == src:
                raise ValidationError(f"the morph target is the focused system {src}; "
                                      "FOCUS the source or name another CORRESPOND TARGET")
            if self.morph_target not in self.systems:
                raise ValidationError(f"the morph target system {self.morph_target} no longer exists")
            if self.systems[self.morph_target].n == 0:
                raise ValidationError(f"the morph target system {self.morph_target} is empty")
            return src, self.morph_target
        others = [k for k, v in sorted(self.systems.items()) if k != src and v.n]
        if len(others) != 1:
            why = "no other system has particles" if not others else f"systems {others} all could be"
            raise ValidationError(f"MORPH needs a destination: {why}; name it with CORRESPOND TARGET k")
        return src, others[0]

    def set_params(self, **changes: float) -> Params:
        """PHYSICS name = value ...: change physics constants (validated by Params).

        Params are immutable, so a change already made from the same params is reused
        (a script toggling a constant validates each combination once)."""
        key = (self.params, tuple(sorted((k, type(v).__name__, v) for k, v in changes.items())))
        try:
            new = _PARAMS_MEMO.get(key)
        except TypeError:  # an unhashable value: replace refuses it
            key, new = None, None
        if new is None:
            new = self.params.replace(**changes)
            if key is not None:
                if len(_PARAMS_MEMO) >= 256:
                    _PARAMS_MEMO.clear()
                _PARAMS_MEMO[key] = new
        self.params = new
        return self.params

    def stop(self) -> None:
        """STOP: pause a morph in progress (sets ``paused``)."""
        self.paused = True

    def go(self) -> None:
        """GO: resume a paused morph."""
        self.paused = False

    def quit(self) -> None:
        """QUIT: stop the running script(s) after this command."""
        self.quit_requested = True


def _three_numbers(v) -> bool:
    """A tuple or list of three plain ints or floats (no bools, arrays or strings)."""
    return type(v) in (tuple, list) and len(v) == 3 and all(type(x) in (float, int) for x in v)


def _check_shape_numbers(what: str, size: float, **lengths: float) -> None:
    """A MAKE_* command's size within ``SIZE_RANGE`` and its lengths within the coordinate
    limit, before any count is estimated from them (1e-320 would divide by zero)."""
    from ..system import COORDINATE_LIMIT, SIZE_RANGE

    lo, hi = SIZE_RANGE
    if not (np.isfinite(size) and lo <= size <= hi):
        raise ValidationError(f"particle size {size:g} is out of range [{lo:g}, {hi:g}]")
    for name, v in lengths.items():
        if not (np.isfinite(v) and abs(v) <= COORDINATE_LIMIT):
            raise ValidationError(f"{what.lower().split('_')[1]} {name} {v:g} is beyond the "
                                  f"coordinate limit of +-{COORDINATE_LIMIT:g}")
