"""PLY particle files (DESIGN §6): vertex x y z nx ny nz size as float32.

Binary little-endian by default, ASCII on request; readable by MeshLab, CloudCompare,
Open3D, trimesh and plyfile. The file is in **world units** (the source data's: the
volume's millimetres, the mesh's units): x y z and size are the model values times
``ParticleSystem.scale``, so a particle file lines up with the mesh ``surfels mesh``
writes from it and with the volume or mesh it was sampled from. The header keeps the
scale for the round trip, ``comment surfels units world scale S``; reading divides by
S, giving back the model units the physics works in (smallest size 1 after sampling).

Layouts read:

- ``surfels units world scale S`` (written since issue 20): world units, scale S;
- ``surfels scale S`` (the old layout): model units, scale S, taken as they are;
- no surfels comment (another tool's file): its units, scale 1.

Colors (issue 23) are the standard ``red green blue`` uchar vertex properties (what
MeshLab, CloudCompare, Open3D and trimesh write and read); a named attribute of the
system is one more float32 vertex property of that name. Reading takes ``red green
blue`` as uchar 0..255, or as floats in [0, 1] (Open3D's float layout), and every other
numeric vertex property that is not x y z nx ny nz size alpha as a named attribute.

Reading tolerates a missing ``size`` (1.0 in file units) and missing normals (estimated
from the neighbors and oriented consistently, see ``estimate_normals``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FileFormatError, SurfelsError, ValidationError
from ..system import ParticleSystem
from .atomic import atomic_path
from .paths import regular_file

WORLD = "world"
"""Layout of files written now: world units, ``comment surfels units world scale S``."""
MODEL = "model"
"""The old layout: model units, ``comment surfels scale S`` (omitted when S was 1)."""
FOREIGN = "foreign"
"""No surfels comment: another tool's file, in its own units, scale 1."""
_F32 = np.finfo(np.float32)


def save(system: ParticleSystem, path, ascii: bool = False) -> Path:
    """Write ``system`` to a PLY file atomically, in world units.

    Args:
        system: the particles (model units; ``system.scale`` is one model unit in world
            units).
        path: target file (``.ply``).
        ascii: write ASCII instead of binary little-endian.

    Returns:
        The path written.

    Raises:
        ValidationError: world positions or sizes (model x scale) that float32 cannot
            hold (beyond +-3.4e38, or sizes below 1.2e-38).
    """
    from plyfile import PlyData, PlyElement

    if not isinstance(system, ParticleSystem):
        raise SurfelsError(f"save needs a ParticleSystem, got {type(system).__name__}")
    scale = float(system.scale)
    world = system.positions * scale
    sizes = system.sizes * scale
    if system.n and not (np.max(np.abs(world)) <= _F32.max and np.max(sizes) <= _F32.max
                         and np.min(sizes) >= _F32.tiny):
        raise ValidationError(f"{Path(path).name}: positions and sizes x the scale {scale:g} "
                              f"(world units, |x| up to {np.max(np.abs(world)):.3g}, sizes "
                              f"{np.min(sizes):.3g}..{np.max(sizes):.3g}) do not fit the "
                              "file's float32")
    dtype = [(k, "<f4") for k in ("x", "y", "z", "nx", "ny", "nz", "size")]
    if system.colors is not None:
        dtype += [(k, "u1") for k in ("red", "green", "blue")]
    dtype += [(k, "<f4") for k in system.attributes]
    v = np.empty(system.n, dtype=dtype)
    for k, col in zip(("x", "y", "z"), world.T):
        v[k] = col
    for k, col in zip(("nx", "ny", "nz"), system.normals.T):
        v[k] = col
    v["size"] = sizes
    if system.colors is not None:
        for k, col in zip(("red", "green", "blue"), to_uint8(system.colors).T):
            v[k] = col
    for k, col in system.attributes.items():
        v[k] = col
    el = PlyElement.describe(v, "vertex")
    comments = [f"surfels units {WORLD} scale {scale!r}"]
    data = PlyData([el], text=ascii, byte_order="<", comments=comments)
    with atomic_path(path) as tmp:
        data.write(str(tmp))
    return Path(path)


def load(path) -> ParticleSystem:
    """Read a PLY particle file, in any of the layouts of the module docstring.

    Args:
        path: a PLY file with a ``vertex`` element holding x, y, z (and optionally
            nx, ny, nz and size).

    Returns:
        The ParticleSystem (float64) in model units, with the file's scale: a file
        written by :func:`save` gives back the system saved (to float32 precision).

    Raises:
        FileFormatError: missing, unreadable or malformed file, or a triangle mesh (a PLY
            with faces: sample it first).
    """
    from plyfile import PlyData

    path = regular_file(path, "PLY file")
    faces = _check_header(path).get("face", 0)
    if faces > 0:   # (refused from its header: a mesh's body need not be read)
        raise FileFormatError(
            f"{path}: a triangle mesh (a PLY with {faces:,} faces), not a particle file; "
            f"sample it into particles first: surfels sample {path} OUT.ply "
            "(Python: surfels.sample_mesh)")
    try:
        data = PlyData.read(str(path))
    except Exception as exc:  # plyfile raises many types on bad input
        raise FileFormatError(f"{path}: not a readable PLY file ({exc})") from exc
    if "vertex" not in data:
        raise FileFormatError(f"{path}: PLY file has no 'vertex' element")
    _check_body(path, data)
    v = data["vertex"].data
    names = v.dtype.names or ()
    missing = [k for k in ("x", "y", "z") if k not in names]
    if missing:
        raise FileFormatError(f"{path}: vertex element lacks {', '.join(missing)}")
    for k in ("x", "y", "z", "nx", "ny", "nz", "size"):
        if k in names and v.dtype[k].kind not in "biuf":
            raise FileFormatError(f"{path}: vertex property {k!r} is a list, not a number")
    layout, scale = units(data.comments, path)
    pos = np.stack([np.asarray(v[k], dtype=np.float64) for k in ("x", "y", "z")], axis=1)
    if not np.all(np.isfinite(pos)):
        raise FileFormatError(f"{path}: vertex positions hold NaN or infinite values")
    sizes = np.asarray(v["size"], dtype=np.float64) if "size" in names else np.ones(len(pos))
    if not np.all(np.isfinite(sizes)) or np.any(sizes <= 0):
        raise FileFormatError(f"{path}: sizes must be finite and > 0")
    if layout == WORLD:  # back to model units
        pos /= scale
        sizes /= scale
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(sizes)) and np.all(sizes > 0)):
            raise FileFormatError(f"{path}: positions or sizes / the scale {scale:g} leave "
                                  "the float64 range (a scale too small for the file)")
    if all(k in names for k in ("nx", "ny", "nz")):
        nrm = np.stack([np.asarray(v[k], dtype=np.float64) for k in ("nx", "ny", "nz")], axis=1)
        norm = np.linalg.norm(nrm, axis=1)
        bad = ~np.isfinite(norm) | (norm < 1e-9)
        if np.any(bad):
            if bad.all():
                nrm = estimate_normals(pos)
            else:
                nrm[bad] = estimate_normals(pos)[bad]
    else:
        nrm = estimate_normals(pos)
    colors, attributes = read_looks(v, path)
    try:
        return ParticleSystem(pos, nrm, sizes, scale=scale, colors=colors, attributes=attributes)
    except SurfelsError as exc:
        raise FileFormatError(f"{path}: {exc}") from exc


_OWN = frozenset(("x", "y", "z", "nx", "ny", "nz", "size", "red", "green", "blue", "alpha"))


def to_uint8(colors: np.ndarray) -> np.ndarray:
    """(N, 3) uint8 0..255 of (N, 3) float colors in [0, 1] (rounded)."""
    return np.clip(np.rint(np.asarray(colors) * 255.0), 0, 255).astype(np.uint8)


def read_looks(v, path="<PLY>") -> tuple[np.ndarray | None, dict[str, np.ndarray]]:
    """Colors and named attributes of a PLY vertex record array.

    Args:
        v: numpy structured array of the vertex element.
        path: the file, for messages.

    Returns:
        ((N, 3) float colors in [0, 1] or None, {name: (N,) float64}): ``red green blue``
        as integers 0..255 (any integer type) or floats in [0, 1] (a float property above
        1 is read as 0..255); every other scalar numeric property that is not a particle
        field (x y z nx ny nz size alpha) as an attribute.

    Raises:
        FileFormatError: colors out of their range or NaN; attributes with NaN/inf.
    """
    names = v.dtype.names or ()
    colors = None
    if all(k in names for k in ("red", "green", "blue")):
        cols = np.stack([np.asarray(v[k], dtype=np.float64) for k in ("red", "green", "blue")],
                        axis=1)
        ints = all(v.dtype[k].kind in "biu" for k in ("red", "green", "blue"))
        if not ints and cols.size and np.nanmax(cols) <= 1.0:
            pass  # floats in [0, 1]
        else:
            cols = cols / 255.0
        if cols.size and not (np.min(cols) >= 0 and np.max(cols) <= 1):
            raise FileFormatError(f"{path}: vertex colors must be 0..255 (or floats in [0, 1])")
        colors = cols
    attributes = {}
    for k in names:
        if k in _OWN or not k.isidentifier() or v.dtype[k].kind not in "biuf" \
                or v.dtype[k].shape != ():
            continue
        col = np.asarray(v[k], dtype=np.float64)
        if not np.all(np.isfinite(col)):
            raise FileFormatError(f"{path}: vertex property {k!r} holds NaN or infinite values")
        attributes[k] = col
    return colors, attributes


def units(comments, path="<PLY>") -> tuple[str, float]:
    """The layout and scale a PLY header's comments declare.

    Args:
        comments: the header's comment lines (without ``comment``).
        path: the file, for messages.

    Returns:
        (``WORLD``, S) for ``surfels units world scale S``; (``MODEL``, S) for the old
        ``surfels scale S`` (an unreadable S there is 1, as the old reader took it);
        (``FOREIGN``, 1.0) without a surfels comment.

    Raises:
        FileFormatError: a world-layout scale that is not a finite number > 0 (the
            coordinates cannot be brought back to model units without it).
    """
    for c in comments:
        parts = str(c).split()
        if parts[:4] == ["surfels", "units", WORLD, "scale"]:
            try:
                scale = float(parts[4]) if len(parts) == 5 else float("nan")
            except ValueError:
                scale = float("nan")
            if not (np.isfinite(scale) and scale > 0):
                raise FileFormatError(f"{path}: the header's 'comment {c}' needs one finite "
                                      "scale > 0 (the length of one model unit in the file's "
                                      "units)")
            return WORLD, scale
    for c in comments:
        parts = str(c).split()
        if len(parts) == 3 and parts[:2] == ["surfels", "scale"]:
            try:
                return MODEL, float(parts[2])
            except ValueError:
                return MODEL, 1.0
    return FOREIGN, 1.0


def file_units(path) -> tuple[str, float]:
    """:func:`units` of a PLY file, from its header alone (``surfels info``)."""
    path = regular_file(path, "PLY file")
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"end_header")
    lines = head[:end if end >= 0 else len(head)].split(b"\n")
    return units([ln.split(None, 1)[1].decode(errors="replace") if len(ln.split()) > 1 else ""
                  for ln in lines if ln.split()[:1] == [b"comment"]], path)


def _check_header(path: Path) -> dict[str, int]:
    """Refuse element declarations plyfile would pass on to numpy unchecked: a negative or
    non-integer count, or a non-empty element without properties (numpy's memmap then
    dies of a floating-point exception, taking the process with it). Returns each
    element's declared count ({} where plyfile is left to refuse the header)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return {}  # plyfile refuses it in its own words
    elements: list[list] = []  # [name, count, properties]
    for line in head[:end].split(b"\n"):
        parts = line.split()
        if len(parts) >= 2 and parts[0] == b"element":
            name = parts[1].decode(errors="replace")
            try:
                count = int(parts[2]) if len(parts) == 3 else -1
            except ValueError:
                count = -1
            if count < 0:
                raise FileFormatError(f"{path}: element {name!r} declares {b' '.join(parts[2:])!r} "
                                      "elements; a count is a whole number >= 0")
            elements.append([name, count, 0])
        elif parts[:1] == [b"property"] and elements:
            elements[-1][2] += 1
    for name, count, props in elements:
        if count > 0 and props == 0:
            raise FileFormatError(f"{path}: element {name!r} declares {count} elements but "
                                  "no property")
    return {name: count for name, count, _ in elements}


def _check_body(path: Path, data) -> None:
    """Refuse a PLY body that holds more than its header declares (a header claiming 50
    vertices over 117 rows would load 50 silently): extra text rows, or extra bytes after
    fixed-size binary elements."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"end_header")
    if end < 0:
        return  # plyfile read it, so the header is longer than 64 KiB: nothing to compare
    body = end + len(b"end_header")
    body += 2 if head[body:body + 2] == b"\r\n" else 1
    declared = sum(el.count for el in data.elements)
    if data.text:
        with open(path, "rb") as fh:
            fh.seek(body)
            rows = sum(1 for line in fh if line.strip())
        if rows > declared:
            raise FileFormatError(f"{path}: holds {rows} data rows but its header declares "
                                  f"{declared} elements ({_counts(data)})")
        return
    if any(p.__class__.__name__ == "PlyListProperty" for el in data.elements
           for p in el.properties):
        return  # list lengths vary: the size says nothing
    need = sum(el.count * el.data.dtype.itemsize for el in data.elements)
    have = path.stat().st_size - body
    if have > need and not _blank_tail(path, body + need, have - need):
        raise FileFormatError(f"{path}: holds {have - need} bytes beyond the {need} its header "
                              f"declares ({_counts(data)})")


def _blank_tail(path: Path, start: int, size: int) -> bool:
    """Whether the ``size`` bytes from ``start`` are a few bytes of whitespace (some
    writers end a binary body with a newline)."""
    if size > 16:
        return False
    with open(path, "rb") as fh:
        fh.seek(start)
        return not fh.read(size).strip()


def _counts(data) -> str:
    return ", ".join(f"{el.count} {el.name}" for el in data.elements)


TANGENT_WEIGHT = 2.0
"""Weight of the off-tangent-plane step in ``estimate_normals``' spanning tree."""


def estimate_normals(positions: np.ndarray, k: int = 12) -> np.ndarray:
    """Unit normals of a point set, oriented consistently.

    Each normal is the smallest principal axis of its k nearest neighbors. Orientation
    is propagated over a minimum spanning tree of the k-NN graph weighted by
    1 - |n_i . n_j| (Hoppe et al. 1992) plus TANGENT_WEIGHT x the mean of |n_i . d| and
    |n_j . d| for the unit direction d between the two points, so the tree steps along
    the sheet rather than across a thin part to the sheet behind (whose normal is parallel
    too): against the meshes' own normals the flipped share fell from 2.9 % to 0.2 % on
    4,000 points of the scanned bunny, 5.5 % to 3.6 % on the cow and 11.3 % to 7.3 % on
    pymeshlab's chameleon (k = 12). It starts in every connected piece from its point
    farthest from the piece's centroid, whose normal is turned outward, and then the
    piece as a whole is turned outward where most of it faces its centroid (the sum of
    n . (p - centroid) is negative; a thin spike's tip at the farthest point had turned the
    whole chameleon inside out at k = 16).

    Args:
        positions: (N, 3) points.
        k: neighbors per point.

    Returns:
        (N, 3) unit normals.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
    from scipy.spatial import cKDTree

    pos = np.asarray(positions, dtype=np.float64)
    n = len(pos)
    if n < 3:
        return np.tile([0.0, 0.0, 1.0], (n, 1))
    k = min(k, n - 1)
    _, idx = cKDTree(pos).query(pos, k=k + 1)
    nb = pos[idx] - pos[idx].mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", nb, nb)
    _, vecs = np.linalg.eigh(cov)
    nrm = vecs[:, :, 0]
    rows = np.repeat(np.arange(n), k)
    cols = idx[:, 1:].ravel()
    w = 1.0 - np.abs(np.einsum("ij,ij->i", nrm[rows], nrm[cols])) + 1e-6
    d = pos[cols] - pos[rows]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    w += TANGENT_WEIGHT * 0.5 * (np.abs(np.einsum("ij,ij->i", nrm[rows], d))
                                 + np.abs(np.einsum("ij,ij->i", nrm[cols], d)))
    graph = coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    graph = graph.maximum(graph.T)
    mst = minimum_spanning_tree(graph)
    mst = mst + mst.T
    ncomp, labels = connected_components(mst, directed=False)
    for c in range(ncomp):
        members = np.flatnonzero(labels == c)
        centroid = pos[members].mean(axis=0)
        root = members[np.argmax(np.linalg.norm(pos[members] - centroid, axis=1))]
        if np.dot(nrm[root], pos[root] - centroid) < 0:
            nrm[root] = -nrm[root]
        order, pred = breadth_first_order(mst, root, directed=False)
        for node in order[1:]:
            if np.dot(nrm[node], nrm[pred[node]]) < 0:
                nrm[node] = -nrm[node]
        arm = pos[members] - centroid
        out = float(np.sum(np.einsum("ij,ij->i", nrm[members], arm)))
        if out < -1e-3 * float(np.sum(np.linalg.norm(arm, axis=1))):   # (a flat piece: no say)
            nrm[members] = -nrm[members]
    return nrm
