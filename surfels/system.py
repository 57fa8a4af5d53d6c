"""ParticleSystem: the state of one oriented particle system as plain arrays.

A particle has a position p (3,), a unit normal n (3,), a size s (scalar, the
thesis' §5.3.2 "size"; its radius is rad = r(1,1) s / 2), a linear velocity, a
normal velocity, and three flags: ``active`` (heated: it moves), ``oriented``
(the orientation potentials act on it) and ``selected`` (highlighted).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .errors import ValidationError

R11 = float(np.sqrt(3.0))
"""Natural spacing r(1,1) of two size-1 particles (thesis §5.3.2, footnote: 1.73205)."""
COORDINATE_LIMIT = 1e12
"""Largest |coordinate| of a particle (and of a tool or point a command names)."""
SIZE_RANGE = (1e-9, 1e9)
"""Smallest and largest particle size."""


def check_coordinates(name: str, arr: np.ndarray) -> None:
    """Raise ValidationError when a finite (N,3) array holds a coordinate beyond
    ``COORDINATE_LIMIT`` (naming the first offending row)."""
    if arr.size and not np.max(np.abs(arr)) <= COORDINATE_LIMIT:
        bad = int(np.argmax(np.max(np.abs(arr), axis=1) > COORDINATE_LIMIT))
        raise ValidationError(f"{name}: row {bad} holds {arr[bad].tolist()}, beyond the coordinate "
                              f"limit of +-{COORDINATE_LIMIT:g}")


def check_sizes(name: str, sizes: np.ndarray) -> None:
    """Raise ValidationError unless every size is finite and within ``SIZE_RANGE``."""
    lo, hi = SIZE_RANGE
    if sizes.size and not (np.min(sizes) >= lo and np.max(sizes) <= hi):
        bad = int(np.argmax(~((sizes >= lo) & (sizes <= hi))))
        raise ValidationError(f"{name}: particle {bad} has size {sizes[bad]:.6g}; sizes must be "
                              f"finite and within [{lo:g}, {hi:g}]")


def natural_spacing(size_a, size_b=None):
    """r(s_a, s_b) = r(1,1) (s_a + s_b) / 2 (thesis EQ 28).

    Args:
        size_a: size(s), scalar or array.
        size_b: size(s); defaults to size_a.

    Returns:
        Natural spacing, same shape as the broadcast inputs (length units).
    """
    size_a = np.asarray(size_a, dtype=np.float64)
    size_b = size_a if size_b is None else np.asarray(size_b, dtype=np.float64)
    return R11 * (size_a + size_b) / 2.0


def radius(size):
    """rad(a) = r(1,1) s_a / 2 (thesis EQ 32)."""
    return R11 * np.asarray(size, dtype=np.float64) / 2.0


def _as_matrix(name: str, value, n: int | None) -> np.ndarray:
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be numeric, got {type(value).__name__}") from exc
    if arr.ndim == 1 and arr.size == 3 and n in (None, 1):
        arr = arr.reshape(1, 3)
    if arr.size == 0:
        arr = arr.reshape(0, 3)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValidationError(f"{name} must have shape (N, 3), got {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValidationError(f"{name} has {arr.shape[0]} rows, expected {n}")
    if not np.all(np.isfinite(arr)):
        bad = int(np.argwhere(~np.isfinite(arr))[0, 0])
        raise ValidationError(f"{name} holds a non-finite value (first at particle {bad})")
    return np.ascontiguousarray(arr)


def _as_vector(name: str, value, n: int, default, dtype) -> np.ndarray:
    if value is None:
        return np.full(n, default, dtype=dtype)
    arr = np.array(value, dtype=dtype)
    if arr.ndim == 0:
        arr = np.full(n, arr, dtype=dtype)
    if arr.shape != (n,):
        raise ValidationError(f"{name} must have shape ({n},), got {arr.shape}")
    return arr


def normalize_rows(v: np.ndarray, name: str = "normals", tol: float = 0.0) -> np.ndarray:
    """Return unit rows of v (N,3); raise if a row is (near) zero.

    Rows whose length is already within ``tol`` of 1 are returned unchanged (so float32
    data read from a file keeps its exact values and saves back bit for bit).
    """
    big = np.max(np.abs(v), axis=1) if v.size else np.zeros(0)
    if np.any(big > 1e150):  # |v| would overflow: scale those rows (only directions matter)
        v = np.where((big > 1e150)[:, None], v / np.where(big > 1e150, big, 1.0)[:, None], v)
    norm = np.linalg.norm(v, axis=1)
    if np.any(norm < 1e-12):
        bad = int(np.argmax(norm < 1e-12))
        raise ValidationError(f"{name}: row {bad} is zero and has no direction")
    norm[np.abs(norm - 1.0) <= tol] = 1.0
    return v / norm[:, None]


@dataclass
class ParticleSystem:
    """Struct-of-arrays state of N oriented particles.

    Attributes:
        positions: (N, 3) float64 centers (length units).
        normals: (N, 3) float64 unit normals.
        sizes: (N,) float64 sizes (> 0); radius = r(1,1) size / 2.
        velocities: (N, 3) float64 linear velocities.
        normal_velocities: (N, 3) float64 velocities of the normals.
        active: (N,) bool, heated particles that move.
        oriented: (N,) bool, particles the orientation potentials act on.
        selected: (N,) bool, highlighted particles.
    """

    positions: np.ndarray
    normals: np.ndarray
    sizes: np.ndarray | None = None
    velocities: np.ndarray | None = None
    normal_velocities: np.ndarray | None = None
    active: np.ndarray | None = None
    oriented: np.ndarray | None = None
    selected: np.ndarray | None = None
    scale: float = 1.0
    """Length of one model unit in the source data's units (volume sampling records it)."""
    version: int = field(default=0, compare=False)
    """Bumped on every change of the particle set (add/remove), so caches know to rebuild."""

    def __post_init__(self):
        self.positions = _as_matrix("positions", self.positions, None)
        n = self.positions.shape[0]
        self.normals = normalize_rows(_as_matrix("normals", self.normals, n), tol=1e-6)
        check_coordinates("positions", self.positions)
        self.sizes = _as_vector("sizes", self.sizes, n, 1.0, np.float64)
        if not np.all(np.isfinite(self.sizes)) or np.any(self.sizes <= 0):
            raise ValidationError("sizes must be finite and > 0")
        check_sizes("sizes", self.sizes)
        self.velocities = (np.zeros((n, 3)) if self.velocities is None
                           else _as_matrix("velocities", self.velocities, n))
        self.normal_velocities = (np.zeros((n, 3)) if self.normal_velocities is None
                                  else _as_matrix("normal_velocities", self.normal_velocities, n))
        self.active = _as_vector("active", self.active, n, True, bool)
        self.oriented = _as_vector("oriented", self.oriented, n, True, bool)
        self.selected = _as_vector("selected", self.selected, n, False, bool)
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise ValidationError(f"scale must be finite and > 0, got {self.scale}")
        self._buffers: dict[str, tuple] = {}  # extend's (buffer, view handed out) by array

    # ------------------------------------------------------------------ basics
    _ARRAYS = ("positions", "normals", "sizes", "velocities", "normal_velocities",
               "active", "oriented", "selected")

    def __len__(self) -> int:
        return self.positions.shape[0]

    @property
    def n(self) -> int:
        """Number of particles."""
        return self.positions.shape[0]

    @property
    def radii(self) -> np.ndarray:
        """(N,) particle radii rad = r(1,1) s / 2 (EQ 32)."""
        return radius(self.sizes)

    def size_range(self) -> tuple[float, float]:
        """(smallest, largest) size; O(1) after ``extend`` (it keeps them up to date),
        O(N) after any other change of ``sizes``."""
        cached = getattr(self, "_size_bounds", None)
        if cached is not None and cached[0] is self.sizes:
            return cached[1], cached[2]
        if self.n == 0:
            return float("inf"), float("-inf")
        lo, hi = float(self.sizes.min()), float(self.sizes.max())
        self._size_bounds = (self.sizes, lo, hi)
        return lo, hi

    @property
    def centroid(self) -> np.ndarray:
        """(3,) mean position (zeros for an empty system)."""
        return self.positions.mean(axis=0) if self.n else np.zeros(3)

    @classmethod
    def empty(cls) -> "ParticleSystem":
        """A system with no particles."""
        return cls(np.zeros((0, 3)), np.zeros((0, 3)))

    def copy(self) -> "ParticleSystem":
        """Deep copy."""
        return ParticleSystem(**{k: getattr(self, k).copy() for k in self._ARRAYS},
                              scale=self.scale)

    def subset(self, index) -> "ParticleSystem":
        """A new system holding the particles picked by a bool mask or index array."""
        index = self._index(index)
        return ParticleSystem(**{k: getattr(self, k)[index].copy() for k in self._ARRAYS},
                              scale=self.scale)

    def _index(self, index) -> np.ndarray:
        index = np.asarray(index)
        if index.dtype == bool:
            if index.shape != (self.n,):
                raise ValidationError(f"mask must have shape ({self.n},), got {index.shape}")
            return np.flatnonzero(index)
        index = index.astype(np.int64, copy=False).reshape(-1)
        if index.size and (index.min() < -self.n or index.max() >= self.n):
            raise ValidationError(f"particle index out of range 0..{self.n - 1}")
        return index

    # ------------------------------------------------------------- editing
    def add(self, positions, normals, sizes=None, active=True, oriented=True,
            selected=False) -> np.ndarray:
        """Append particles in place.

        Args:
            positions: (K, 3) centers.
            normals: (K, 3) normals (normalized here).
            sizes: (K,) or scalar sizes, default 1.
            active, oriented, selected: flags, scalar or (K,).

        Returns:
            (K,) indices of the new particles.
        """
        positions = _as_matrix("positions", positions, None)
        k = positions.shape[0]
        other = ParticleSystem(positions, normals, sizes,
                               active=np.broadcast_to(active, (k,)).copy(),
                               oriented=np.broadcast_to(oriented, (k,)).copy(),
                               selected=np.broadcast_to(selected, (k,)).copy(), scale=self.scale)
        return self.extend(other)

    def extend(self, other: "ParticleSystem") -> np.ndarray:
        """Append all particles of ``other`` in place, converting units through the scales.

        An empty system takes ``other``'s scale; otherwise ``other``'s positions, velocities
        and sizes are expressed in this system's model units (world = model x scale).
        The arrays become views of buffers with room to grow, so a run of small appends
        costs O(1) per particle; arrays held from before the call keep their old rows
        and length (the new rows land beyond them).

        Returns:
            (K,) indices of the appended particles.
        """
        if self.n == 0:
            self.scale = other.scale
        factor = other.scale / self.scale
        start = self.n
        total = start + other.n
        if factor != 1.0:
            moved = other.positions * factor
            check_coordinates("positions", moved)
            check_sizes("sizes", other.sizes * factor)
        lo, hi = self.size_range()
        if other.n:
            lo = min(lo, float(other.sizes.min()) * factor)
            hi = max(hi, float(other.sizes.max()) * factor)
        rows = {}
        for k in self._ARRAYS:
            value = getattr(other, k)
            if factor != 1.0 and k in ("positions", "velocities", "sizes"):
                value = value * factor
            rows[k] = value
        self._append_rows(rows, start, total, lo, hi)
        return np.arange(start, self.n)

    def append_one(self, position, normal, size: float) -> int:
        """Append one particle, at rest, active, oriented and not selected, in O(1).

        The caller has checked it (``Session.add_particle`` does, in Python floats): a
        finite position within ``COORDINATE_LIMIT`` and a unit normal in this system's
        model units, a size within ``SIZE_RANGE``; nothing is checked here.

        Args:
            position: (3,) floats.
            normal: (3,) floats of length 1.
            size: the particle's size.

        Returns:
            Index of the new particle.
        """
        start = self.n
        lo, hi = self.size_range()
        self._append_rows({"positions": position, "normals": normal, "sizes": size,
                           "velocities": 0.0, "normal_velocities": 0.0, "active": True,
                           "oriented": True, "selected": False},
                          start, start + 1, min(lo, size), max(hi, size), row=True)
        return start

    def _append_rows(self, rows: dict, start: int, total: int, lo: float, hi: float,
                     row: bool = False) -> None:
        """Write ``rows[k]`` as rows start..total of every array (views of buffers with room
        to grow: amortized O(1) per row; arrays held from before keep their old rows and
        length); (lo, hi) become the cached size range. ``row``: each ``rows[k]`` is one
        row's values (total = start + 1), not an array of rows."""
        buffers = getattr(self, "_buffers", None)
        if buffers is None:
            buffers = self._buffers = {}
        for k in self._ARRAYS:
            cur = getattr(self, k)
            buf, view = buffers.get(k, (None, None))
            if not (cur is view and buf.shape[0] >= total):
                # appends double the room (amortized O(1) per particle); the first fill is exact
                buf = np.empty((max(total, 2 * start),) + cur.shape[1:], dtype=cur.dtype)
                buf[:start] = cur
            if row:
                buf[start] = rows[k]  # an index is cheaper than a slice
            else:
                buf[start:total] = rows[k]
            view = buf[:total]
            buffers[k] = (buf, view)
            setattr(self, k, view)
        self._size_bounds = (self.sizes, lo, hi)
        self.version += 1

    def remove(self, index) -> None:
        """Delete the particles picked by a bool mask or index array, in place."""
        keep = np.ones(self.n, dtype=bool)
        keep[self._index(index)] = False
        for k in self._ARRAYS:
            setattr(self, k, getattr(self, k)[keep])
        self.version += 1

    @staticmethod
    def concatenate(systems) -> "ParticleSystem":
        """One system holding the particles of every system in ``systems``."""
        systems = list(systems)
        if not systems:
            return ParticleSystem.empty()
        return ParticleSystem(**{k: np.concatenate([getattr(s, k) for s in systems])
                                 for k in ParticleSystem._ARRAYS}, scale=systems[0].scale)

    # ---------------------------------------------------------- transforms
    def translate(self, offset) -> None:
        """Move every particle by ``offset`` (3,), in place."""
        offset = np.asarray(offset, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(offset)):
            raise ValidationError("translation must be finite")
        self.positions += offset

    def rotate(self, axis, angle_deg: float, center=None) -> None:
        """Rotate positions, normals and velocities about an axis, in place.

        Args:
            axis: (3,) rotation axis (any non-zero length).
            angle_deg: angle in degrees, right-handed about ``axis``.
            center: (3,) point on the axis; the centroid by default.
        """
        rot = rotation_matrix(axis, angle_deg)
        self.apply_rotation(rot, self.centroid if center is None else center)

    def apply_rotation(self, rot: np.ndarray, center) -> None:
        """Apply a 3x3 rotation matrix about ``center``, in place."""
        center = np.asarray(center, dtype=np.float64).reshape(3)
        self.positions = (self.positions - center) @ rot.T + center
        self.normals = self.normals @ rot.T
        self.velocities = self.velocities @ rot.T
        self.normal_velocities = self.normal_velocities @ rot.T

    def __repr__(self) -> str:
        if self.n == 0:
            return "ParticleSystem(0 particles)"
        return (f"ParticleSystem({self.n} particles, sizes {self.sizes.min():g}..{self.sizes.max():g}, "
                f"{int(self.active.sum())} active, {int(self.selected.sum())} selected)")


def rotation_matrix(axis, angle_deg: float) -> np.ndarray:
    """3x3 right-handed rotation by ``angle_deg`` degrees about ``axis`` (Rodrigues)."""
    axis = np.asarray(axis, dtype=np.float64).reshape(3)
    big = float(np.max(np.abs(axis)))
    if not (np.isfinite(big) and big > 0):
        raise ValidationError(f"rotation axis must be a non-zero finite vector, got {axis.tolist()}")
    if big > 1e150:  # |axis| would overflow: only the direction matters
        axis = axis / big
    norm = np.linalg.norm(axis)
    if norm < 1e-12:
        raise ValidationError(f"rotation axis must be a non-zero finite vector, got {axis.tolist()}")
    if not np.isfinite(angle_deg):
        raise ValidationError("rotation angle must be finite")
    x, y, z = axis / norm
    t = np.radians(angle_deg)
    c, s = np.cos(t), np.sin(t)
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + s * k + (1 - c) * (k @ k)
