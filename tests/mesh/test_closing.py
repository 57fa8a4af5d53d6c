"""The closing passes on small hand-made configurations."""

from __future__ import annotations

import numpy as np

from surfels.mesh import Mesh, mesh_quality
from surfels.mesh.closing import (boundary_half_edges, close_holes, fill_three_cycles, mend_fins,
                                  pinched_vertices, select_manifold)
from surfels.mesh.holes import mend_pinches

UP = np.array([0.0, 0.0, 1.0])


def hexagon(with_center=True):
    ang = np.radians(np.arange(6) * 60.0)
    ring = np.stack([np.cos(ang), np.sin(ang), np.zeros(6)], axis=1)
    pos = np.vstack([ring, [[0.0, 0.0, 0.0]]]) if with_center else ring
    return pos, np.tile(UP, (len(pos), 1))


def test_overlapping_diagonals_keep_one_better_triangle_pair():
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1.05, 0], [0, 1, 0]], dtype=float)
    nrm = np.tile(UP, (4, 1))
    cand = np.array([[0, 1, 2], [0, 2, 3], [0, 1, 3], [1, 2, 3]])  # both diagonals
    faces = select_manifold(cand, np.zeros(4), pos, nrm)
    q = mesh_quality(Mesh(pos, faces))
    assert len(faces) == 2 and q.non_manifold_edges == 0 and q.boundary_loops == 1
    # a candidate running an edge the same way as an accepted face is refused
    faces = select_manifold(np.array([[0, 1, 2], [0, 1, 3]]), np.zeros(2), pos, nrm)
    assert len(faces) == 1


def test_forced_faces_come_first_and_candidates_fit_around_them():
    pos, nrm = hexagon()
    fan = np.array([[6, i, (i + 1) % 6] for i in range(6)])
    overlap = np.array([[0, 1, 2], [6, 0, 2]])
    faces = select_manifold(overlap, np.zeros(2), pos, nrm, keep=fan[:3])
    assert len(faces) == 3  # both candidates overlap the kept wedges
    faces = select_manifold(fan[3:], np.zeros(3), pos, nrm, keep=fan[:3])
    assert len(faces) == 6 and mesh_quality(Mesh(pos, faces)).euler == 1


def disc():
    """A hexagonal fan (centre 6, ring 0..5) inside an annulus to a bigger ring 7..12."""
    pos, _ = hexagon()
    pos = np.vstack([pos, 2.2 * pos[:6]])
    inner, outer = np.arange(6), np.arange(7, 13)
    ann = []
    for i in range(6):
        j = (i + 1) % 6
        ann += [[inner[i], outer[i], outer[j]], [inner[i], outer[j], inner[j]]]
    fan = [[6, i, (i + 1) % 6] for i in range(6)]
    return pos, np.tile(UP, (len(pos), 1)), np.array(fan), np.array(ann), outer


def test_three_cycle_pass_fills_a_missed_triangle_but_not_a_lone_one():
    pos, nrm, fan, ann, _ = disc()
    full = np.vstack([fan, ann])
    out = fill_three_cycles(np.delete(full, 2, axis=0), pos, nrm)
    assert len(out) == len(full)
    assert {tuple(np.roll(f, -np.argmin(f))) for f in out.tolist()} == \
        {tuple(np.roll(f, -np.argmin(f))) for f in full.tolist()}
    q = mesh_quality(Mesh(pos, out))
    assert q.boundary_loops == 1 and q.euler == 1 and q.inconsistent_edges == 0
    assert len(fill_three_cycles(fan[:1], pos, nrm, manifold=False)) == 1


def test_close_holes_fills_holes_not_rims():
    ring_pos, ring_nrm, _, ann, outer = disc()
    ring_pos = ring_pos.copy()
    ring_pos[6] = [0.0, 0.0, 5.0]  # the centre particle is no part of the annulus
    q0 = mesh_quality(Mesh(ring_pos, ann))
    assert q0.boundary_loops == 2 and q0.euler == 0 and q0.inconsistent_edges == 0
    closed = close_holes(ann, ring_pos, ring_nrm, max_edges=6)
    q = mesh_quality(Mesh(ring_pos, closed))
    assert len(closed) == len(ann) + 4  # the 6-gon hole in 4 triangles, the rim left open
    assert q.boundary_loops == 1 and q.euler == 1 and q.inconsistent_edges == 0
    assert set(boundary_half_edges(closed, len(ring_pos)).ravel()) == set(outer)
    # too small a limit leaves the hole
    assert len(close_holes(ann, ring_pos, ring_nrm, max_edges=5)) == len(ann)
    # fill faces face the same way as the mesh
    fn = Mesh(ring_pos, closed).face_normals()
    assert np.all(fn[:, 2] > 0.99)


def test_drop_islands_removes_slivers_only_beside_a_big_component():
    from surfels.mesh.closing import drop_islands

    _, _, fan, ann, _ = disc()
    big = np.vstack([fan, ann])                     # 18 faces on vertices 0..12
    lone = np.array([[13, 14, 15]])
    out = drop_islands(np.vstack([big, lone]), 16)
    assert len(out) == len(big) and not np.isin([13, 14, 15], out).any()
    assert len(drop_islands(lone, 16)) == 1        # alone it is the surface
    tet = np.array([[13, 15, 14], [13, 14, 16], [13, 16, 15], [14, 15, 16]])
    assert len(drop_islands(np.vstack([big, tet]), 17)) == len(big) + 4  # closed: kept


def test_mend_fins_closes_a_pinched_hole_on_a_cube_edge_and_keeps_a_rims_corners():
    import trimesh

    import surfels
    from surfels.mesh import triangulate

    # at this size the sampled box's edge left a 4-edge hole both of whose diagonals were
    # edges already, next to a fin whose tip was a non-manifold vertex (pymeshlab's cube
    # at 0.028 the same)
    box = surfels.sample_mesh(trimesh.creation.box(extents=(1.07, 1.07, 1.07)), size=0.024,
                              iterations=10)
    q = triangulate(box).quality()
    assert q.watertight and q.components == 1 and q.genus_per_component == (0.0,)
    # an open sheet's rim corners are their own tips: nothing is taken off
    ring_pos, ring_nrm, _, ann, _ = disc()
    assert np.array_equal(mend_fins(ann, ring_pos, ring_nrm), ann)
    # a closed fan's faces each have one boundary edge: none is a fin
    pos, nrm = hexagon()
    fan = np.array([[6, i, (i + 1) % 6] for i in range(6)])
    assert np.array_equal(mend_fins(fan, pos, nrm), fan)


def octahedron(center, flip_up=False):
    """(6, 3) vertices and (8, 3) outward faces of a unit octahedron at ``center``; vertex
    5 is the top (the bottom with ``flip_up``, turned half a turn about x, so two can touch
    there)."""
    v = np.array([[1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0], [0, 0, -1], [0, 0, 1]], float)
    if flip_up:
        v[:, 2] *= -1
        v[:, 1] *= -1
    f = [[i, (i + 1) % 4, 5] for i in range(4)] + [[(i + 1) % 4, i, 4] for i in range(4)]
    return v + center, np.array(f)


def test_mend_pinches_gives_a_vertex_where_two_surfaces_touch_to_one_of_them():
    from surfels.mesh.quality import vertex_fans

    a_v, a_f = octahedron([0, 0, 0])
    b_v, b_f = octahedron([0, 0, 2], flip_up=True)       # its bottom is a's top
    pos = np.concatenate([a_v, b_v[:5]])
    faces = np.concatenate([a_f, np.where(b_f == 5, 5, b_f + 6)])   # b's 0-4 are 6-10
    nrm = pos - np.where(pos[:, 2:3] > 1.0, [[0, 0, 2]], [[0, 0, 0]])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)

    def pinches(f):
        lab = vertex_fans(f, pos.shape[0])
        fans, first = np.unique(lab, return_index=True)
        return int(np.sum(np.bincount(f.ravel()[first], minlength=pos.shape[0]) > 1))

    assert pinches(faces) == 1 and boundary_half_edges(faces, pos.shape[0]).size == 0
    assert np.flatnonzero(pinched_vertices(faces, pos.shape[0])).tolist() == [5]
    mended = mend_pinches(faces, pos, nrm, np.ones(pos.shape[0]))
    assert pinches(mended) == 0 and boundary_half_edges(mended, pos.shape[0]).size == 0
    q = mesh_quality(Mesh.from_particles(pos, mended, nrm))
    assert q.watertight and q.manifold and q.components == 2
    assert np.sum(np.any(mended == 5, axis=1)) == 4      # one fan of 4 faces keeps it
    # a mesh without pinches comes back as it was
    assert np.array_equal(mend_pinches(a_f, a_v, a_v, np.ones(6)), a_f)


def test_a_sampled_cube_meshes_closed_and_manifold():
    import pytest

    import surfels
    from surfels.mesh import triangulate

    pytest.importorskip("pymeshlab")
    import os

    import pymeshlab

    path = os.path.join(os.path.dirname(pymeshlab.__file__), "tests", "sample_meshes", "cube.obj")
    cube = surfels.sample_mesh(path, size=0.028)
    q = triangulate(cube).quality()   # one corner's faces formed two fans (a pinch)
    assert q.watertight and q.manifold and q.genus_per_component == (0.0,)
