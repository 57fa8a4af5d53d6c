"""Coloring particles by their properties (thesis §10: "particles could be treated as
solid colored objects, where the colors would be representative of certain particle
properties").

Attributes (the ``color`` argument of the renderer):

- ``"system"``: one color per particle system (categorical palette).
- ``"size"``: particle size through a viridis-like colormap.
- ``"selection"``: selected particles highlighted, the rest neutral.
- ``"active"``: heated (active) particles highlighted, the rest neutral.
- ``"pair"``: correspondence pair id, one color per pair (``pairs=`` gives the ids; -1
  means unpaired and is drawn neutral).
- ``"curvature"``: the local standard deviation of normals (thesis EQ 5, §4.2.5; §10
  suggests it to set curved regions apart from flat ones) through the colormap.
- ``"normal"``: the normal as RGB (0.5 + 0.5 n).
- ``"rgb"``: the particles' own colors (``ParticleSystem.colors``, issue 23; a system
  without colors is drawn neutral). ``None`` / ``"auto"`` (the renderer's default) is
  ``"rgb"`` when some system has colors, else ``"system"``.
- the name of a named attribute (``ParticleSystem.attributes``) through the colormap.
- an RGB triple (components in [0, 1]) for one uniform color;
- per system, an (N,) array of scalars (colormap) or an (N, 3) array of RGB.
"""

from __future__ import annotations

import colorsys

import numpy as np

from ..errors import ValidationError
from ..physics.neighbors import neighbor_pairs

ATTRIBUTES = ("system", "size", "selection", "active", "pair", "curvature", "normal", "rgb")
"""The named color attributes."""
SCALAR_ATTRIBUTES = ("size", "curvature")
"""Attributes drawn through the colormap (their range matters across frames)."""

CURVATURE_CUTOFF = 1.5
"""Neighborhood of the curvature measure, in natural spacings r(s_i, s_j): the first
ring of neighbors of a settled sheet (at ~0.99) and not the second (at ~1.71)."""

NEUTRAL = (0.72, 0.72, 0.74)
"""Color of particles that an attribute does not single out."""
HIGHLIGHT = (1.0, 0.55, 0.1)
"""Color of selected / active particles."""

# tab10: distinct colors for the first systems
PALETTE = np.array([
    (0.122, 0.467, 0.706), (1.000, 0.498, 0.055), (0.173, 0.627, 0.173),
    (0.839, 0.153, 0.157), (0.580, 0.404, 0.741), (0.549, 0.337, 0.294),
    (0.890, 0.467, 0.761), (0.498, 0.498, 0.498), (0.737, 0.741, 0.133),
    (0.090, 0.745, 0.812)], dtype=np.float32)

# viridis sampled at 9 evenly spaced points, linearly interpolated between them
_VIRIDIS = np.array([
    (0.267004, 0.004874, 0.329415), (0.282623, 0.140926, 0.457517),
    (0.253935, 0.265254, 0.529983), (0.206756, 0.371758, 0.553117),
    (0.163625, 0.471133, 0.558148), (0.127568, 0.566949, 0.550556),
    (0.134692, 0.658636, 0.517649), (0.266941, 0.748751, 0.440573),
    (0.993248, 0.906157, 0.143936)])


# the other named maps, as control points evenly spaced over [0, 1]
COLORMAPS = {
    "viridis": _VIRIDIS,
    "gray": np.array([(0.0, 0.0, 0.0), (1.0, 1.0, 1.0)]),
    "hot": np.array([(0.0416, 0.0, 0.0), (1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.0, 1.0, 1.0)]),
    "bone": np.array([(0.0, 0.0, 0.0), (0.319, 0.319, 0.444), (0.652, 0.777, 0.777),
                      (1.0, 1.0, 1.0)]),
    "coolwarm": np.array([(0.230, 0.299, 0.754), (0.865, 0.865, 0.865), (0.706, 0.016, 0.150)]),
}
"""Named colormaps (matplotlib-like, piecewise linear); ``"labels"`` is the categorical
palette of integer values (``categorical``)."""
COLORMAP_NAMES = tuple(COLORMAPS) + ("labels",)


def named_colormap(values, name: str = "viridis", vmin: float | None = None,
                   vmax: float | None = None) -> np.ndarray:
    """Scalars (N,) -> RGB (N, 3) float32 through the colormap ``name``.

    Args:
        values: (N,) scalars.
        name: one of ``COLORMAP_NAMES``; ``"labels"`` rounds the values to integer ids
            and gives each its palette color (0 too: label 0 is the first color).
        vmin, vmax: the range mapped to the two ends (defaults: the values' range).

    Raises:
        ValidationError: an unknown name.
    """
    key = str(name).lower()
    if key == "labels":
        return categorical(np.rint(np.nan_to_num(np.asarray(values, np.float64))).astype(np.int64))
    if key not in COLORMAPS:
        raise ValidationError(f"unknown colormap {name!r}; known: {', '.join(COLORMAP_NAMES)}")
    return colormap(values, vmin, vmax, COLORMAPS[key])


def colormap(values, vmin: float | None = None, vmax: float | None = None,
             table: np.ndarray = _VIRIDIS) -> np.ndarray:
    """Scalars (N,) -> RGB (N, 3) float32 through a viridis-like map.

    Args:
        values: (N,) scalars.
        vmin, vmax: the range mapped to the two ends (defaults: the values' range).
        table: (M, 3) control colors evenly spaced over [0, 1] (viridis by default).
    """
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.size == 0:
        return np.zeros((0, 3), np.float32)
    lo = float(np.nanmin(v)) if vmin is None else float(vmin)
    hi = float(np.nanmax(v)) if vmax is None else float(vmax)
    span = hi - lo
    t = np.zeros_like(v) if span <= 1e-12 else np.clip((v - lo) / span, 0.0, 1.0)
    t = np.nan_to_num(t, nan=0.0)
    x = t * (len(table) - 1)
    k = np.minimum(x.astype(np.int64), len(table) - 2)
    w = (x - k)[:, None]
    return ((1 - w) * table[k] + w * table[k + 1]).astype(np.float32)


def categorical(ids) -> np.ndarray:
    """Integer ids (N,) -> RGB (N, 3) float32; ids < 0 get the neutral color.

    Ids below 10 take the tab10 palette; larger ids (correspondence pairs) walk the
    hue circle by the golden ratio so that neighbouring ids differ.
    """
    ids = np.asarray(ids, dtype=np.int64).reshape(-1)
    out = np.empty((ids.size, 3), np.float32)
    out[:] = NEUTRAL
    small = (ids >= 0) & (ids < len(PALETTE))
    out[small] = PALETTE[ids[small]]
    big = ids >= len(PALETTE)
    if np.any(big):
        uniq, inv = np.unique(ids[big], return_inverse=True)
        hues = (uniq * 0.6180339887498949) % 1.0
        sat = 0.55 + 0.35 * ((uniq * 0.381966) % 1.0)
        rgb = np.array([colorsys.hsv_to_rgb(hh, ss, 0.95) for hh, ss in zip(hues, sat)],
                       dtype=np.float32).reshape(-1, 3)
        out[big] = rgb[inv]
    return out


def normal_deviation(system, cutoff: float = CURVATURE_CUTOFF) -> np.ndarray:
    """Local standard deviation of normals, per particle (thesis EQ 5).

    sigma_i = sqrt( (1/n) sum_{j in S_i} |nbar_i - n_j|^2 ), S_i being particle i and
    its neighbors within ``cutoff`` x r(s_i, s_j) and nbar_i their mean normal. Zero on
    a flat sheet; for unit normals it is sqrt(1 - |nbar_i|^2), which grows as the
    surface bends (about d / (sqrt 2 R) for spacing d on a sphere of radius R).

    Args:
        system: a ParticleSystem.
        cutoff: neighborhood in natural spacings.

    Returns:
        (N,) float64, dimensionless, in [0, 1] for unit normals.
    """
    pos, nrm = system.positions, system.normals
    n = pos.shape[0]
    if n == 0:
        return np.zeros(0)
    pairs = neighbor_pairs(pos, system.sizes, cutoff=cutoff)
    i, j = pairs[:, 0], pairs[:, 1]
    count = 1.0 + np.bincount(i, minlength=n) + np.bincount(j, minlength=n)
    total = nrm.copy()
    for c in range(3):
        total[:, c] += np.bincount(i, weights=nrm[j, c], minlength=n)
        total[:, c] += np.bincount(j, weights=nrm[i, c], minlength=n)
    sq = np.einsum("ij,ij->i", nrm, nrm)
    sq_sum = sq + np.bincount(i, weights=sq[j], minlength=n) + np.bincount(j, weights=sq[i],
                                                                          minlength=n)
    mean = total / count[:, None]
    var = sq_sum / count - np.einsum("ij,ij->i", mean, mean)
    return np.sqrt(np.clip(var, 0.0, None))


def check_rgb(value, name="color") -> np.ndarray:
    rgb = np.asarray(value, dtype=np.float64).reshape(-1)
    if rgb.shape != (3,) or not np.all(np.isfinite(rgb)) or rgb.min() < 0 or rgb.max() > 1:
        raise ValidationError(f"{name} must be 3 numbers in [0, 1], got {value!r}")
    return rgb.astype(np.float32)


def is_rgb(value) -> bool:
    """True when ``value`` reads as one RGB triple (not an attribute name or an array)."""
    if isinstance(value, str):
        return False
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return a.shape == (3,)


def attribute_values(systems, color, pairs=None) -> list:
    """The raw per-particle values behind a color choice, one entry per system.

    Scalar attributes give (N,) float arrays, categorical ones (N,) int arrays, RGB
    choices (N, 3) float32 arrays. ``colorize`` turns them into RGB; animations use
    the scalar ones to fix one range for all frames.

    Args:
        systems: list of ParticleSystem.
        color: an attribute name, an RGB triple, or a list of per-system arrays.
        pairs: for ``"pair"``: one (N,) int array of pair ids per system (-1 unpaired).
    """
    color = resolve_color(systems, color)
    if isinstance(color, str):
        name = color.lower()
        if name not in ATTRIBUTES:
            if any(color in s.attributes for s in systems):
                return [np.asarray(s.attributes.get(color, np.zeros(s.n)), np.float64)
                        for s in systems]
            raise ValidationError(f"unknown color attribute {color!r}; use one of "
                                  f"{', '.join(ATTRIBUTES)}, a named attribute of the "
                                  "particles, an RGB triple or arrays")
        if name == "rgb":
            return [np.tile(np.float32(NEUTRAL), (s.n, 1)) if s.colors is None
                    else s.colors.astype(np.float32) for s in systems]
        if name == "system":
            return [np.full(s.n, k, np.int64) for k, s in enumerate(systems)]
        if name == "size":
            return [np.asarray(s.sizes, np.float64) for s in systems]
        if name == "selection":
            return [np.where(s.selected, -2, -1).astype(np.int64) for s in systems]
        if name == "active":
            return [np.where(s.active, -2, -1).astype(np.int64) for s in systems]
        if name == "curvature":
            return [normal_deviation(s) for s in systems]
        if name == "normal":
            return [(0.5 + 0.5 * s.normals).astype(np.float32) for s in systems]
        # pair
        if pairs is None:
            raise ValidationError("color 'pair' needs pairs=: one array of pair ids "
                                  "(-1 for unpaired) per system")
        if not isinstance(pairs, (list, tuple)):
            pairs = [pairs]
        if len(pairs) != len(systems):
            raise ValidationError(f"pairs has {len(pairs)} arrays for {len(systems)} systems")
        out = []
        for s, p in zip(systems, pairs):
            p = np.asarray(p).reshape(-1)
            if p.shape != (s.n,) or not np.issubdtype(p.dtype, np.integer):
                raise ValidationError(f"pair ids must be {s.n} integers, got {p.dtype} "
                                      f"{p.shape}")
            out.append(p.astype(np.int64))
        return out
    if is_rgb(color):
        rgb = check_rgb(color)
        return [np.tile(rgb, (s.n, 1)) for s in systems]
    arrays = list(color) if isinstance(color, (list, tuple)) else [color]
    if len(arrays) != len(systems):
        raise ValidationError(f"color holds {len(arrays)} arrays for {len(systems)} systems")
    out = []
    for s, a in zip(systems, arrays):
        a = np.asarray(a)
        if a.shape == (s.n, 3):
            a = a.astype(np.float32)
            if not np.all(np.isfinite(a)) or (a.size and (a.min() < 0 or a.max() > 1)):
                raise ValidationError("RGB color arrays must be finite and in [0, 1]")
            out.append(a)
        elif a.shape == (s.n,):
            out.append(a.astype(np.float64))
        else:
            raise ValidationError(f"a color array must be ({s.n},) scalars or ({s.n}, 3) "
                                  f"RGB, got {a.shape}")
    return out


def resolve_color(systems, color):
    """The color choice ``None`` / ``"auto"`` stands for: ``"rgb"`` when some system has
    colors, else ``"system"``; any other choice as it is."""
    if color is None or (isinstance(color, str) and color.lower() == "auto"):
        return "rgb" if any(getattr(s, "colors", None) is not None for s in systems) else "system"
    return color


def scalar_range(values: list) -> tuple[float, float] | None:
    """(min, max) over every float (N,) array in ``values`` (None if there are none)."""
    found = [v for v in values if v.ndim == 1 and v.dtype.kind == "f" and v.size]
    if not found:
        return None
    return (float(min(np.nanmin(v) for v in found)), float(max(np.nanmax(v) for v in found)))


def colorize(values: list, vrange: tuple[float, float] | None = None) -> list:
    """Per-system values from ``attribute_values`` -> per-system RGB (N, 3) float32.

    Args:
        values: as returned by ``attribute_values``.
        vrange: (vmin, vmax) of the colormap for scalar values (default: their range).
    """
    if vrange is None:
        vrange = scalar_range(values)
    out = []
    for v in values:
        if v.ndim == 2:
            out.append(v.astype(np.float32))
        elif v.dtype.kind == "f":
            out.append(colormap(v, *vrange))
        else:
            rgb = categorical(v)
            rgb[v == -2] = HIGHLIGHT
            out.append(rgb)
    return out


def particle_colors(systems, color=None, pairs=None, vrange=None) -> list:
    """RGB (N, 3) float32 per system for a color choice (see module docstring)."""
    return colorize(attribute_values(systems, color, pairs), vrange)
