"""ParticleSystem: the state of one oriented particle system as plain arrays.

A particle has a position p (3,), a unit normal n (3,), a size s (scalar, the
thesis' §5.3.2 "size"; its radius is rad = r(1,1) s / 2), a linear velocity, a
normal velocity, and three flags: ``active`` (heated: it moves), ``oriented``
(the orientation potentials act on it) and ``selected`` (highlighted).

A system may also carry per-particle looks (issue 23): ``colors``, (N, 3) float64 RGB
in [0, 1] (uint8 input is divided by 255), and ``attributes``, named (N,) float64
arrays (a volume's intensity or label, ...). Both are optional (``None`` / ``{}``): a
system without them costs nothing extra anywhere. Every operation that adds, removes,
reorders or copies particles carries them (``copy``, ``subset``, ``remove``, ``add``,
``extend``, ``append_one``, ``concatenate``); see ``add`` for what new particles take.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .columns import Columns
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


def as_colors(value, n: int | None = None, name: str = "colors") -> np.ndarray:
    """(N, 3) float64 RGB in [0, 1] from floats in [0, 1] or uint8 (0..255).

    Integer arrays are read as 0..255 and divided by 255; float arrays must already lie in
    [0, 1]. An (N, 4) RGBA array drops its alpha. A single (3,) color is one row.

    Raises:
        ValidationError: wrong shape, non-finite values or values out of range.
    """
    arr = np.asarray(value)
    if arr.ndim == 1 and arr.shape[0] in (3, 4) and n in (None, 1):
        arr = arr.reshape(1, -1)
    if arr.ndim != 2 or arr.shape[1] not in (3, 4):
        raise ValidationError(f"{name} must have shape (N, 3) RGB, got {arr.shape}")
    arr = arr[:, :3]
    if n is not None and arr.shape[0] != n:
        raise ValidationError(f"{name} has {arr.shape[0]} rows, expected {n}")
    if arr.dtype.kind in "biu":
        if arr.size and (arr.min() < 0 or arr.max() > 255):
            raise ValidationError(f"{name}: integer colors must lie in 0..255")
        return np.ascontiguousarray(arr, dtype=np.float64) / 255.0
    try:
        arr = np.array(arr, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"{name} must be numeric RGB") from exc
    if arr.size and not (np.min(arr) >= 0.0 and np.max(arr) <= 1.0):
        raise ValidationError(f"{name}: float colors must be finite and within [0, 1] "
                              "(pass uint8 for 0..255)")
    return np.ascontiguousarray(arr)


def as_attributes(value, n: int) -> dict[str, np.ndarray]:
    """``{name: (N,) float64}`` from a mapping of names to length-N arrays (or scalars).

    Raises:
        ValidationError: a name that is not an identifier, a wrong length or NaN/inf.
    """
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ValidationError(f"attributes must be a dict name -> (N,) array, got "
                              f"{type(value).__name__}")
    out = {}
    for key, col in value.items():
        if not (isinstance(key, str) and key.isidentifier()) or key in _RESERVED:
            raise ValidationError(f"attribute name {key!r} must be an identifier other than "
                                  f"{', '.join(_RESERVED)}")
        try:
            arr = np.array(col, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValidationError(f"attribute {key!r} must be numeric") from exc
        if arr.ndim == 0:
            arr = np.full(n, float(arr))
        if arr.shape != (n,):
            raise ValidationError(f"attribute {key!r} must have shape ({n},), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValidationError(f"attribute {key!r} holds a non-finite value")
        out[key] = arr
    return out


_RESERVED = ("x", "y", "z", "nx", "ny", "nz", "size", "red", "green", "blue", "alpha")
"""Names an attribute may not take (the PLY particle file's own properties)."""


def nearest_rows(points: np.ndarray, new: np.ndarray) -> np.ndarray:
    """(K,) index of the nearest of ``points`` (N, 3) to each row of ``new`` (K, 3)."""
    from scipy.spatial import cKDTree

    if len(new) == 0:
        return np.zeros(0, dtype=np.int64)
    return cKDTree(points).query(new, k=1)[1].astype(np.int64)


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
class ParticleSystem(Columns):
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
        colors: (N, 3) float64 RGB in [0, 1], or None (the system has no colors).
        attributes: named (N,) float64 arrays (empty when none).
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
    colors: np.ndarray | None = None
    attributes: dict | None = None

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
        if self.colors is not None:
            self.colors = as_colors(self.colors, n)
        self.attributes = as_attributes(self.attributes, n)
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
        """Deep copy (colors and attributes included)."""
        return ParticleSystem(**{k: getattr(self, k).copy() for k in self._ARRAYS},
                              scale=self.scale, **self._looks(slice(None)))

    def subset(self, index) -> "ParticleSystem":
        """A new system holding the particles picked by a bool mask or index array (in
        that order, with their colors and attributes)."""
        index = self._index(index)
        return ParticleSystem(**{k: getattr(self, k)[index].copy() for k in self._ARRAYS},
                              scale=self.scale, **self._looks(index))

    @property
    def has_looks(self) -> bool:
        """Whether the system carries colors or named attributes."""
        return self.colors is not None or bool(self.attributes)

    def _looks(self, index) -> dict:
        """``colors`` and ``attributes`` keyword arguments for the rows ``index``."""
        return {"colors": None if self.colors is None else self.colors[index].copy(),
                "attributes": {k: v[index].copy() for k, v in self.attributes.items()}}

    def looks_state(self) -> dict:
        """The colors and attributes by reference, for a snapshot: ``{"colors": array or
        None, "attributes": {name: array}}``; ``set_looks_state`` puts them back."""
        return {"colors": self.colors, "attributes": dict(self.attributes)}

    def set_looks_state(self, state: dict) -> None:
        """Put back what ``looks_state`` returned (no copy, no check)."""
        self.colors = state["colors"]
        self.attributes = dict(state["attributes"])

    def blend_looks(self, a, b, t=0.5) -> dict:
        """Looks between particles ``a`` and ``b`` (index arrays (K,)): (1 - t) x a's +
        t x b's, as ``colors`` / ``attributes`` keyword arguments of ``add`` (empty for a
        system without looks). ``t``: scalar or (K,) in [0, 1]."""
        if not self.has_looks:
            return {}
        a, b = self._index(a), self._index(b)
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        out = {"attributes": {k: (1 - t) * v[a] + t * v[b] for k, v in self.attributes.items()}}
        if self.colors is not None:
            tt = t[..., None] if t.ndim else t
            out["colors"] = np.clip((1 - tt) * self.colors[a] + tt * self.colors[b], 0.0, 1.0)
        return out

    def assign(self, other: "ParticleSystem") -> None:
        """Make this system (the same object) hold copies of ``other``'s particles: every
        array, the colors and attributes, the scale; bumps ``version``. The columns are
        filled anew for ``other``'s particles."""
        for entry in self.__dict__.get("_cols", {}).values():
            values, fill = entry
            rows = fill(self, other.positions) if callable(fill) else fill
            entry[0] = np.broadcast_to(np.asarray(rows, dtype=values.dtype),
                                       (other.n,) + values.shape[1:]).copy()
        for k in self._ARRAYS:
            setattr(self, k, getattr(other, k).copy())
        self.colors = None if other.colors is None else other.colors.copy()
        self.attributes = {k: v.copy() for k, v in other.attributes.items()}
        self.scale = other.scale
        self._size_bounds = None
        self.version += 1

    def set_colors(self, colors) -> None:
        """Give every particle a color: (N, 3) floats in [0, 1], uint8, or one (3,) color
        for all; ``None`` drops the colors."""
        if colors is None:
            self.colors = None
            return
        arr = np.asarray(colors)
        if arr.ndim == 1:
            arr = np.broadcast_to(as_colors(arr, 1), (self.n, 3))
        self.colors = np.array(as_colors(arr, self.n))

    def set_attribute(self, name: str, values) -> None:
        """Set (or, with ``values`` None, drop) the named float attribute (N,)."""
        if values is None:
            self.attributes.pop(name, None)
            return
        self.attributes.update(as_attributes({name: values}, self.n))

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
            selected=False, colors=None, attributes=None, parents=None) -> np.ndarray:
        """Append particles in place.

        Colors and attributes of the new particles, in this order of precedence: the
        ``colors`` / ``attributes`` given; else, with ``parents``, the parents' values
        (a birth takes its parent's look); else, when this system has colors or
        attributes, the value of the **nearest existing particle** to each new position
        (so that an edit never leaves the system half colored). A value given for a
        system without colors gives the existing particles mid grey (0.5) and this
        attribute 0.

        Args:
            positions: (K, 3) centers.
            normals: (K, 3) normals (normalized here).
            sizes: (K,) or scalar sizes, default 1.
            active, oriented, selected: flags, scalar or (K,).
            colors: (K, 3) RGB (floats in [0, 1] or uint8) or one (3,) color, optional.
            attributes: {name: (K,) or scalar}, optional (missing names are filled as
                for omitted colors).
            parents: (K,) indices of existing particles the new ones are born from.

        Returns:
            (K,) indices of the new particles.
        """
        positions = _as_matrix("positions", positions, None)
        k = positions.shape[0]
        if colors is not None:
            colors = as_colors(colors)
            if colors.shape[0] == 1 and k != 1:
                colors = np.repeat(colors, k, axis=0)
        attributes = dict(attributes or {})
        if self.n and (self.colors is not None and colors is None
                       or any(a not in attributes for a in self.attributes)):
            src = (self._index(parents) if parents is not None
                   else nearest_rows(self.positions, positions))
            if src.shape != (k,):
                raise ValidationError(f"parents must have shape ({k},), got {src.shape}")
            if self.colors is not None and colors is None:
                colors = self.colors[src]
            for a, v in self.attributes.items():
                attributes.setdefault(a, v[src])
        other = ParticleSystem(positions, normals, sizes,
                               active=np.broadcast_to(active, (k,)).copy(),
                               oriented=np.broadcast_to(oriented, (k,)).copy(),
                               selected=np.broadcast_to(selected, (k,)).copy(), scale=self.scale,
                               colors=colors, attributes=attributes)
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
        self._append_looks(other, start, total)
        self._append_rows(rows, start, total, lo, hi)
        return np.arange(start, self.n)

    def _append_looks(self, other: "ParticleSystem", start: int, total: int) -> None:
        """Append ``other``'s colors and attributes as rows start..total (before the
        arrays grow). A look one side lacks is filled: colors mid grey (0.5), attributes 0,
        unless this system is empty (then it just takes ``other``'s)."""
        if not (self.has_looks or other.has_looks):
            return
        grow = self._grow
        if self.colors is not None or other.colors is not None:
            mine = self.colors if self.colors is not None else np.full((start, 3), 0.5)
            theirs = other.colors if other.colors is not None else np.full((other.n, 3), 0.5)
            self.colors = grow("colors", mine, theirs, start, total)
        for a in set(self.attributes) | set(other.attributes):
            mine = self.attributes.get(a)
            mine = np.zeros(start) if mine is None else mine
            theirs = other.attributes.get(a)
            theirs = np.zeros(other.n) if theirs is None else theirs
            self.attributes[a] = grow("attr:" + a, mine, theirs, start, total)

    def _grow(self, key: str, cur: np.ndarray, rows, start: int, total: int) -> np.ndarray:
        """``cur`` with ``rows`` written at start..total, in a buffer with room to grow."""
        buffers = getattr(self, "_buffers", None)
        if buffers is None:
            buffers = self._buffers = {}
        buf, view = buffers.get(key, (None, None))
        if not (cur is view and buf.shape[0] >= total):
            buf = np.empty((max(total, 2 * start),) + cur.shape[1:], dtype=cur.dtype)
            buf[:start] = cur
        buf[start:total] = rows
        view = buf[:total]
        buffers[key] = (buf, view)
        return view

    def append_one(self, position, normal, size: float) -> int:
        """Append one particle, at rest, active, oriented and not selected, in O(1) (O(N)
        for a system with colors or attributes: it takes the nearest particle's, see ``add``).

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
        if self.has_looks:  # the nearest particle's look (see ``add``)
            src = int(np.argmin(np.sum((self.positions - np.asarray(position)) ** 2, axis=1)))
            if self.colors is not None:
                self.colors = self._grow("colors", self.colors, self.colors[src], start, start + 1)
            for a, v in self.attributes.items():
                self.attributes[a] = self._grow("attr:" + a, v, v[src], start, start + 1)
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
        if self.__dict__.get("_cols"):
            pos = np.asarray(rows["positions"], dtype=np.float64).reshape(-1, 3)
            self._append_columns(pos, start, total)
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
        # (take of the kept rows: a bool mask indexes (N, 3) rows 4x slower)
        rows = np.flatnonzero(keep)
        for k in self._ARRAYS:
            setattr(self, k, getattr(self, k).take(rows, axis=0))
        if self.colors is not None:
            self.colors = self.colors.take(rows, axis=0)
        self.attributes = {a: v.take(rows, axis=0) for a, v in self.attributes.items()}
        for entry in self.__dict__.get("_cols", {}).values():
            entry[0] = entry[0].take(rows, axis=0)
        self.version += 1

    @staticmethod
    def concatenate(systems) -> "ParticleSystem":
        """One system holding the particles of every system in ``systems``."""
        systems = list(systems)
        if not systems:
            return ParticleSystem.empty()
        looks = {"colors": None, "attributes": {}}
        if any(s.has_looks for s in systems):  # a look some systems lack is filled as in extend
            if any(s.colors is not None for s in systems):
                looks["colors"] = np.concatenate([np.full((s.n, 3), 0.5) if s.colors is None
                                                  else s.colors for s in systems])
            names = sorted(set().union(*(s.attributes for s in systems)))
            looks["attributes"] = {a: np.concatenate([s.attributes.get(a, np.zeros(s.n))
                                                      for s in systems]) for a in names}
        return ParticleSystem(**{k: np.concatenate([getattr(s, k) for s in systems])
                                 for k in ParticleSystem._ARRAYS}, scale=systems[0].scale,
                              **looks)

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


def normalize_scale(system: ParticleSystem) -> ParticleSystem:
    """Rescale in place so the smallest particle has size 1 (§7.0 step 3).

    Positions, velocities and sizes are divided by the smallest size s0, and
    ``system.scale`` is multiplied by s0, so world = positions x scale still holds.
    """
    if system.n == 0:
        return system
    s0 = float(system.sizes.min())
    if s0 != 1.0:
        system.positions = system.positions / s0
        system.velocities = system.velocities / s0
        system.sizes = system.sizes / s0
        system.scale = system.scale * s0
        system.version += 1
    return system
