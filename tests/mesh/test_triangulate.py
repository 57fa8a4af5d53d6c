"""Triangulation (thesis §8.1 + closing): closed, manifold, outward meshes from closed
particle surfaces; the thesis' filters hold; an open sheet stays open with one rim."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

import surfels
from surfels.errors import ValidationError
from surfels.mesh import mesh_quality, triangulate
from surfels.mesh.triangulate import candidate_triangles

CLOSED = ["sphere", "torus", "two spheres", "heterogeneous", "sphere (generated)",
          "torus (generated)", "heterogeneous (generated)"]


def face_normal_deviation(mesh):
    fn = mesh.face_normals()
    cos = np.einsum("fk,fck->fc", fn, mesh.vertex_normals[mesh.faces])
    return np.degrees(np.arccos(np.clip(cos, -1, 1))).max()


@pytest.mark.parametrize("name", CLOSED)
def test_closed_surfaces_give_closed_manifold_outward_meshes(closed_systems, name):
    system, euler = closed_systems[name]
    mesh = triangulate(system)
    q = mesh_quality(mesh)
    assert q.boundary_edges == 0 and q.boundary_loops == 0
    assert q.non_manifold_edges == 0 and q.non_manifold_vertices == 0
    assert q.inconsistent_edges == 0 and q.degenerate_faces == 0
    assert q.euler_per_component == euler
    assert q.genus_per_component == tuple((2 - e) / 2 for e in euler)
    assert q.outward and all(v > 0 for v in q.signed_volume_per_component)
    assert face_normal_deviation(mesh) < 60.0
    # every particle is a vertex, and vertices are the particles
    assert mesh.n_vertices == system.n
    np.testing.assert_array_equal(mesh.vertices, system.positions[mesh.particle_index])
    # independent check by trimesh
    tm = mesh.to_trimesh()
    assert tm.is_watertight and tm.is_winding_consistent
    assert tm.euler_number == sum(euler)
    assert tm.volume > 0


def test_open_sheet_has_one_rim_and_no_holes():
    from surfels.mesh.closing import boundary_half_edges

    for system in (surfels.plane(), surfels.plane(10, 10, size=2.0)):
        mesh = triangulate(system)
        q = mesh_quality(mesh)
        assert q.boundary_loops == 1
        assert q.components == 1 and q.euler == 1  # a disc: chi = 1 with one boundary
        assert np.isnan(q.genus_per_component[0])  # open: no genus printed
        assert q.vertices == system.n
        assert q.non_manifold_edges == 0 and q.inconsistent_edges == 0
        assert q.faces >= 2 * 9 * 9  # every lattice triangle (+ notches of the rim)
        # the boundary runs only through rim particles (fewer than 6 lattice neighbors)
        a = surfels.rest_spacing(system.sizes[0])
        d = np.linalg.norm(system.positions[:, None] - system.positions[None], axis=2)
        rim = np.sum(d < 1.1 * a, axis=1) - 1 < 6
        bverts = mesh.particle_index[boundary_half_edges(mesh.faces, mesh.n_vertices)]
        assert rim[bverts].all()


def test_sheet_with_a_hole_keeps_the_hole():
    s = surfels.plane(20, 20)
    hole = np.linalg.norm(s.positions[:, :2], axis=1) < 6.0
    s = s.subset(~hole)
    q = mesh_quality(triangulate(s))
    assert q.boundary_loops == 2  # the rim and the big hole (> max_hole_edges)
    assert q.euler == 0


def test_a_hole_is_closed_unless_the_limits_forbid(settled_sphere):
    from surfels.mesh.closing import boundary_half_edges

    s = settled_sphere.copy()
    # remove two neighboring particles: their ring of ~8 neighbors bounds a hole
    where = s.positions[100].copy()
    d = np.linalg.norm(s.positions - where, axis=1)
    s.remove([100, int(np.argsort(d)[1])])
    m_open = triangulate(s, max_hole_edges=5, fill_side_factor=0, max_loop_edges=0)
    q_open = mesh_quality(m_open)
    bv = m_open.vertices[np.unique(boundary_half_edges(m_open.faces, m_open.n_vertices))]
    assert q_open.boundary_loops >= 1
    assert np.sum(np.linalg.norm(bv - where, axis=1) < 2 * surfels.R11) >= 6
    q = mesh_quality(triangulate(s))
    assert q.watertight and q.euler == 2 and q.vertices == s.n


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_jitter_of_a_tenth_radius_still_closes(settled_sphere, seed):
    s = settled_sphere.copy()
    rng = np.random.default_rng(seed)
    s.positions += rng.normal(size=s.positions.shape) * 0.1 * s.radii[:, None]
    q = mesh_quality(triangulate(s))
    assert q.watertight and q.manifold and q.consistently_oriented and q.outward
    assert q.euler == 2


def test_orientation_follows_the_particle_normals(settled_sphere):
    inward = settled_sphere.copy()
    inward.normals = -inward.normals
    q = mesh_quality(triangulate(inward))
    assert q.watertight and q.consistently_oriented
    assert q.signed_volume_per_component[0] < 0  # faces now counter-clockwise about -n


def _brute_force_candidates(pos, nrm, sizes, side_factor=3.0, min_angle=25.0,
                            max_angle=130.0, max_normal_angle=60.0):
    """Every triple tested against every particle, straight from §8.1 (homogeneous)."""
    rad = surfels.radius(sizes)
    n = len(pos)
    d = np.linalg.norm(pos[:, None] - pos[None], axis=2)
    lim = side_factor * 0.5 * (rad[:, None] + rad[None])
    close = d <= lim
    out = set()
    for i in range(n):
        nb = [j for j in np.flatnonzero(close[i]) if j > i]
        for j, k in itertools.combinations(nb, 2):
            if not close[j, k]:
                continue
            p = pos[[i, j, k]]
            angles = []
            for a in range(3):
                u, v = p[(a + 1) % 3] - p[a], p[(a + 2) % 3] - p[a]
                cos = u @ v / np.linalg.norm(u) / np.linalg.norm(v)
                angles.append(math.degrees(math.acos(cos)))
            if min(angles) < min_angle or max(angles) > max_angle:
                continue
            f = np.cross(p[1] - p[0], p[2] - p[0])
            f /= np.linalg.norm(f)
            if f @ nrm[[i, j, k]].sum(0) < 0:
                f = -f
            if np.min(nrm[[i, j, k]] @ f) < math.cos(math.radians(max_normal_angle)):
                continue
            a, b = p[1] - p[0], p[2] - p[0]
            axb = np.cross(a, b)
            c = p[0] + np.cross(a @ a * b - b @ b * a, axb) / (2 * axb @ axb)
            r2 = (c - p[0]) @ (c - p[0])
            others = np.ones(n, bool)
            others[[i, j, k]] = False
            if np.any(np.sum((pos[others] - c) ** 2, axis=1) < r2 * (1 - 1e-9)):
                continue
            out.add(frozenset((i, j, k)))
    return out


def test_candidates_equal_the_brute_force_thesis_tests():
    s = surfels.sphere(7.0)
    rng = np.random.default_rng(3)
    s.positions += rng.normal(size=s.positions.shape) * 0.15 * s.radii[:, None]
    tri, _ = candidate_triangles(s.positions, s.normals, s.sizes)
    got = {frozenset(t) for t in tri.tolist()}
    assert len(got) == len(tri)
    assert got == _brute_force_candidates(s.positions, s.normals, s.sizes)
    # stored counter-clockwise about the corner normals
    fn = np.cross(s.positions[tri[:, 1]] - s.positions[tri[:, 0]],
                  s.positions[tri[:, 2]] - s.positions[tri[:, 0]])
    assert np.all(np.einsum("fk,fck->fc", fn, s.normals[tri]).sum(1) > 0)


def test_heterogeneous_side_limits_come_from_the_end_radii(closed_systems):
    s, _ = closed_systems["heterogeneous"]
    tri, _ = candidate_triangles(s.positions, s.normals, s.sizes)
    rad = s.radii
    sizes = set()
    for a, b in ((0, 1), (1, 2), (2, 0)):
        i, j = tri[:, a], tri[:, b]
        length = np.linalg.norm(s.positions[i] - s.positions[j], axis=1)
        assert np.all(length <= 1.5 * (rad[i] + rad[j]) + 1e-9)
        sizes |= set(zip(s.sizes[i].tolist(), s.sizes[j].tolist()))
    assert {(1.0, 2.0), (2.0, 2.0), (1.0, 1.0)} <= sizes  # mixed edges are triangulated
    # with the thesis' homogeneous limit (the small radius) the big cap has no triangles
    homo = candidate_triangles(s.positions, s.normals, np.ones(s.n))[0]
    big = s.sizes == 2.0
    assert np.sum(big[tri].all(axis=1)) > 100
    assert np.sum(big[homo].all(axis=1)) == 0


def test_candidates_do_not_depend_on_particle_order_or_rigid_motion(settled_sphere):
    s = settled_sphere
    base = {frozenset(t) for t in candidate_triangles(s.positions, s.normals, s.sizes)[0].tolist()}
    perm = np.random.default_rng(0).permutation(s.n)
    moved = s.subset(perm)
    moved.rotate((1.0, 2.0, 3.0), 37.0)
    moved.translate((5.0, -3.0, 11.0))
    tri = candidate_triangles(moved.positions, moved.normals, moved.sizes)[0]
    assert {frozenset(perm[t]) for t in tri.tolist()} == base
    q = mesh_quality(triangulate(moved))
    assert q.watertight and q.euler == 2


def test_thesis_passes_alone_leave_holes_the_closing_fills(settled_sphere):
    m0 = triangulate(settled_sphere, close=False)
    m1 = triangulate(settled_sphere)
    assert mesh_quality(m0).boundary_edges > 0      # 4-edge holes the thesis cannot see
    assert m1.info["hole_fills"] > 0 and mesh_quality(m1).watertight


def test_tiny_and_empty_systems():
    for s in (surfels.ParticleSystem.empty(), surfels.particle((0, 0, 0)), surfels.plane(2, 1)):
        m = triangulate(s)
        assert m.n_faces == 0
    m = triangulate(surfels.plane(2, 2))
    assert m.n_faces == 2 and mesh_quality(m).boundary_loops == 1


def test_bad_arguments_raise_validation_errors(settled_sphere):
    with pytest.raises(ValidationError):
        triangulate(np.zeros((3, 3)))
    for kw in ({"side_factor": -1}, {"min_angle": 70}, {"max_angle": float("nan")},
               {"max_hole_edges": 2}, {"max_hole_edges": 4.5}, {"max_normal_angle": 200}):
        with pytest.raises(ValidationError):
            triangulate(settled_sphere, **kw)


def test_heterogeneous_system_sampled_from_a_volume_closes():
    g = np.mgrid[-30:30, -30:30, -30:30].astype(float) + 0.5
    s = surfels.sample_volume(np.linalg.norm(g, axis=0) - 22.0, size=1.0, hetero=0.05,
                              iterations=20)
    assert len(np.unique(s.sizes)) > 3 and s.sizes.max() >= 2 * s.sizes.min()
    mesh = triangulate(s)
    q = mesh_quality(mesh)
    assert q.watertight and q.manifold and q.consistently_oriented and q.outward
    assert q.euler_per_component == (2,) and q.genus_per_component == (0.0,)
    assert face_normal_deviation(mesh) < 60.0
