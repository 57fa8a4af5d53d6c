"""Mesh quality report: is it closed, manifold, consistently oriented, and of what genus?"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - types.py imports this module (Mesh.quality)
    from .types import Mesh

#: Components with fewer faces are counted apart as small pieces (debris of a crumpled
#: fold, a lone patch): ``MeshQuality.small_components``.
SMALL_COMPONENT_FACES = 50


@dataclass(frozen=True)
class MeshQuality:
    """Counts and topology of a triangle mesh.

    Attributes:
        vertices, faces, edges: counts.
        isolated_vertices: vertices no face uses (left out of components, Euler, genus).
        boundary_edges: edges in exactly one face.
        boundary_loops: connected chains of boundary edges.
        non_manifold_edges: edges in three or more faces.
        non_manifold_vertices: vertices whose faces form more than one fan.
        inconsistent_edges: two-face edges that both faces run the same way.
        degenerate_faces: faces of zero area or with a repeated vertex.
        components: pieces of faces joined through shared edges (two closed surfaces
            touching at one vertex are two components).
        euler: V - E + F of the whole mesh (used vertices).
        euler_per_component: V - E + F of each component (largest first), a vertex
            counted once per fan of the component's faces around it (so a surface
            pinched at a vertex keeps an integer genus).
        genus_per_component: (2 - chi) / 2 of each closed component; NaN for a
            component with a boundary (an open piece has no genus of its own).
        signed_volume_per_component: enclosed volume (> 0: normals point outwards;
            meaningful for closed components).
        boundary_loops_per_component: boundary loops of each component.
        faces_per_component, boundary_edges_per_component: of each component.
        small_components: components of fewer than ``SMALL_COMPONENT_FACES`` faces.
        small_component_faces: the faces of those.
        max_normal_deviation: largest angle (degrees) between a face normal and the
            vertex normals of its corners; NaN without vertex normals.
    """

    vertices: int
    isolated_vertices: int
    faces: int
    edges: int
    boundary_edges: int
    boundary_loops: int
    non_manifold_edges: int
    non_manifold_vertices: int
    inconsistent_edges: int
    degenerate_faces: int
    components: int
    euler: int
    euler_per_component: tuple
    genus_per_component: tuple
    signed_volume_per_component: tuple
    boundary_loops_per_component: tuple
    max_normal_deviation: float
    faces_per_component: tuple = ()
    boundary_edges_per_component: tuple = ()
    small_components: int = 0
    small_component_faces: int = 0

    @property
    def watertight(self) -> bool:
        """No boundary edges and every edge in exactly two faces."""
        return self.faces > 0 and self.boundary_edges == 0 and self.non_manifold_edges == 0

    @property
    def manifold(self) -> bool:
        return self.non_manifold_edges == 0 and self.non_manifold_vertices == 0

    @property
    def consistently_oriented(self) -> bool:
        return self.inconsistent_edges == 0 and self.non_manifold_edges == 0

    @property
    def outward(self) -> bool:
        """Every closed component encloses positive volume (its normals point outwards);
        False when no component is closed."""
        closed = [v for v, b in zip(self.signed_volume_per_component,
                                    self.boundary_loops_per_component) if b == 0]
        return bool(closed) and all(v > 0 for v in closed)

    def as_dict(self) -> dict:
        d = asdict(self)
        d.update(watertight=self.watertight, manifold=self.manifold,
                 consistently_oriented=self.consistently_oriented, outward=self.outward)
        return d

    def __str__(self) -> str:
        rows = [
            ("vertices", self.vertices), ("isolated vertices", self.isolated_vertices),
            ("faces", self.faces), ("edges", self.edges),
            ("boundary edges", self.boundary_edges), ("boundary loops", self.boundary_loops),
            ("non-manifold edges", self.non_manifold_edges),
            ("non-manifold vertices", self.non_manifold_vertices),
            ("inconsistently oriented edges", self.inconsistent_edges),
            ("degenerate faces", self.degenerate_faces),
            ("components", self.components),
            (f"  of < {SMALL_COMPONENT_FACES} faces", f"{self.small_components} "
             f"({self.small_component_faces} faces)"),
            ("faces per component", _row(self.faces_per_component)),
            ("boundary edges per component", _row(self.boundary_edges_per_component)),
            ("Euler characteristic", self.euler),
            ("Euler per component", _row(self.euler_per_component)),
            ("genus per component (closed)", " ".join(
                "-" if math.isnan(g) else f"{g:g}" for g in self.genus_per_component)),
            ("signed volume per component",
             " ".join(f"{v:.4g}" for v in self.signed_volume_per_component)),
            ("max normal deviation (deg)", f"{self.max_normal_deviation:.1f}"),
            ("watertight", self.watertight), ("manifold", self.manifold),
            ("consistently oriented", self.consistently_oriented),
            ("outward (closed components)", self.outward),
        ]
        w = max(len(r[0]) for r in rows)
        return "\n".join(f"{k:<{w}}  {v}" for k, v in rows)


def _row(values, shown: int = 12) -> str:
    """Space-separated values, the first ``shown`` of them (and how many more)."""
    head = " ".join(map(str, values[:shown]))
    return head + (f" ... (+{len(values) - shown})" if len(values) > shown else "")


def _components(n: int, a: np.ndarray, b: np.ndarray):
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    g = coo_matrix((np.ones(a.size, dtype=np.int8), (a, b)), shape=(n, n))
    return connected_components(g, directed=False)


def mesh_quality(mesh: Mesh) -> MeshQuality:
    """Report on a mesh's topology and orientation (see :class:`MeshQuality`).

    Args:
        mesh: the mesh.

    Returns:
        A :class:`MeshQuality`; ``str()`` of it is a printable table.
    """
    v = mesh.vertices
    f = mesh.faces
    nv, nf = v.shape[0], f.shape[0]
    n = np.int64(max(nv, 1))
    a = f.ravel()
    b = np.roll(f, -1, axis=1).ravel()
    fid = np.repeat(np.arange(nf), 3)
    keys = np.minimum(a, b) * n + np.maximum(a, b)
    uniq, inv, counts = np.unique(keys, return_inverse=True, return_counts=True)
    ne = uniq.size
    per_half = counts[inv]
    boundary = counts == 1
    n_boundary = int(boundary.sum())
    n_nonmanifold = int((counts > 2).sum())
    # orientation: for a two-face edge the sum of its signed directions must be zero
    sign = np.where(a < b, 1, -1)
    dirsum = np.bincount(inv, weights=sign, minlength=ne)
    inconsistent = int(np.sum((counts == 2) & (dirsum != 0)))

    area2 = np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    repeated = (f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])
    degenerate = int(np.sum(repeated | (area2 <= 1e-14)))

    # components: pieces of faces joined through shared edges (two pieces touching at a
    # vertex are two); their Euler characteristics count a vertex once per fan of
    # faces around it in the piece, so a pinched vertex does not make a genus fractional
    used = np.zeros(nv, dtype=bool)
    used[a] = True
    n_isolated = int(nv - used.sum())
    nm_vertices, corner_fan = _fans(f, inv, per_half, fid, nv)
    if nf:
        from .closing import face_components

        flabel = face_components(f, int(n))
        ncomp = int(flabel.max()) + 1
    else:
        flabel, ncomp = np.zeros(0, dtype=np.int64), 0
    fc = np.bincount(flabel, minlength=ncomp)
    edge_face = np.zeros(ne, dtype=np.int64)
    edge_face[inv] = fid                       # one face of each edge
    ec = np.bincount(flabel[edge_face], minlength=ncomp) if ne else np.zeros(ncomp, np.int64)
    fans = np.unique(corner_fan)               # every fan once; its piece is its face's
    first_corner = np.zeros(fans.size, dtype=np.int64)
    if fans.size:
        order_c = np.argsort(corner_fan, kind="stable")
        first_corner = order_c[np.searchsorted(corner_fan[order_c], fans)]
    vc = np.bincount(flabel[first_corner // 3], minlength=ncomp) if fans.size else fc * 0
    chi = vc - ec + fc
    # boundary loops: components of the boundary-edge graph, each in its edge's piece
    be = uniq[boundary]
    ba = be // n
    loops_of = np.zeros(ncomp, dtype=np.int64)
    bc = np.bincount(flabel[edge_face[boundary]], minlength=ncomp) if be.size else fc * 0
    n_loops = 0
    if be.size:
        bb = be % n
        bverts, binv = np.unique(np.concatenate([ba, bb]), return_inverse=True)
        nl, blabel = _components(bverts.size, binv[:be.size], binv[be.size:])
        n_loops = int(nl)
        # (a loop through a vertex two pieces share counts for each piece it bounds)
        loop_piece = np.unique(np.column_stack([blabel[binv[:be.size]],
                                                flabel[edge_face[boundary]]]), axis=0)
        np.add.at(loops_of, loop_piece[:, 1], 1)
    genus = np.where(bc == 0, (2 - chi) / 2.0, np.nan)   # closed pieces only
    # signed volume per component (divergence theorem)
    if nf:
        vol_f = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])) / 6.0
        vol = np.bincount(flabel, weights=vol_f, minlength=ncomp)
    else:
        vol = np.zeros(ncomp)
    order = np.lexsort((-vc, -fc))  # largest component first
    euler = int(used.sum()) - int(ne) + int(nf)
    # normal deviation
    dev = float("nan")
    if mesh.vertex_normals is not None and nf:
        fn = mesh.face_normals()
        vn = mesh.vertex_normals
        cosv = np.stack([np.einsum("ij,ij->i", fn, vn[f[:, c]]) for c in range(3)], axis=1)
        ln = np.linalg.norm(vn[f], axis=2)
        cosv = np.divide(cosv, ln, out=np.ones_like(cosv), where=ln > 0)
        dev = float(np.degrees(np.arccos(np.clip(cosv.min(), -1.0, 1.0))))
    return MeshQuality(
        vertices=int(nv), isolated_vertices=n_isolated, faces=int(nf), edges=int(ne),
        boundary_edges=n_boundary,
        boundary_loops=n_loops, non_manifold_edges=n_nonmanifold,
        non_manifold_vertices=nm_vertices, inconsistent_edges=inconsistent,
        degenerate_faces=degenerate, components=int(ncomp), euler=euler,
        euler_per_component=tuple(int(x) for x in chi[order]),
        genus_per_component=tuple(float(x) for x in genus[order]),
        signed_volume_per_component=tuple(float(x) for x in vol[order]),
        boundary_loops_per_component=tuple(int(x) for x in loops_of[order]),
        max_normal_deviation=dev,
        faces_per_component=tuple(int(x) for x in fc[order]),
        boundary_edges_per_component=tuple(int(x) for x in bc[order]),
        small_components=int(np.sum(fc < SMALL_COMPONENT_FACES)),
        small_component_faces=int(fc[fc < SMALL_COMPONENT_FACES].sum()))


def vertex_fans(faces: np.ndarray, nv: int) -> np.ndarray:
    """(3F,) fan label of each corner (face, slot) = 3 * face + slot: the corners at a
    vertex linked through the two-face edges they share there are one fan, and a vertex
    with corners in more than one fan is a pinch (a non-manifold vertex)."""
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    n = np.int64(max(nv, 1))
    a, b = f.ravel(), np.roll(f, -1, axis=1).ravel()
    _, inv, counts = np.unique(np.minimum(a, b) * n + np.maximum(a, b), return_inverse=True,
                               return_counts=True)
    return _fans(f, inv, counts[inv], np.repeat(np.arange(f.shape[0]), 3), nv)[1]


def _fans(f, inv, per_half, fid, nv) -> tuple[int, np.ndarray]:
    """The fans of faces around each vertex (corners at a vertex linked through the
    two-face edges they share there).

    Returns:
        (vertices with more than one fan, (3F,) fan label of each corner).
    """
    nf = f.shape[0]
    if nf == 0:
        return 0, np.zeros(0, dtype=np.int64)
    # corner id (face, slot) = 3 * face + slot; half-edge h = 3 * face + slot runs
    # f[slot] -> f[slot + 1], touching corners (face, slot) and (face, slot + 1)
    h = np.arange(3 * nf)
    slot = h % 3
    c0 = h
    c1 = fid * 3 + (slot + 1) % 3
    va = f.ravel()
    # pair up half-edges of the same undirected two-face edge
    two = per_half == 2
    hh = h[two]
    order = np.argsort(inv[two], kind="stable")
    hh = hh[order]
    p, q = hh[0::2], hh[1::2]
    # corners at the same vertex: half-edge p's corner at va[p] matches whichever of
    # q's corners sits at that vertex
    qa0 = va[q] == va[p]
    src = np.concatenate([c0[p], c1[p]])
    dst = np.concatenate([np.where(qa0, c0[q], c1[q]), np.where(qa0, c1[q], c0[q])])
    ncomp, label = _components(3 * nf, src, dst)
    corner_vertex = f.ravel()
    pairs = np.unique(corner_vertex.astype(np.int64) * np.int64(ncomp) + label)
    fans = np.bincount(pairs // np.int64(ncomp), minlength=nv)
    return int(np.sum(fans > 1)), label.astype(np.int64)
