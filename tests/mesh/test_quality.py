"""The mesh quality report on meshes whose topology is known by construction."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from surfels.mesh import Mesh, mesh_quality

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])  # outward


def test_tetrahedron_is_closed_genus_zero_and_outward():
    q = mesh_quality(Mesh(TET_V, TET_F))
    assert (q.vertices, q.faces, q.edges) == (4, 4, 6)
    assert q.watertight and q.manifold and q.consistently_oriented and q.outward
    assert q.euler == 2 and q.genus_per_component == (0.0,)
    assert q.signed_volume_per_component[0] == pytest.approx(1 / 6)
    assert np.isnan(q.max_normal_deviation)  # no vertex normals given
    q = mesh_quality(Mesh(np.vstack([TET_V, [[5.0, 5.0, 5.0]]]), TET_F))
    assert q.isolated_vertices == 1 and q.components == 1 and q.euler == 2 and q.watertight


def test_open_flipped_and_inside_out():
    q = mesh_quality(Mesh(TET_V, TET_F[:3]))
    assert q.boundary_edges == 3 and q.boundary_loops == 1 and q.euler == 1
    assert np.isnan(q.genus_per_component[0]) and not q.watertight  # open: no genus
    assert q.boundary_edges_per_component == (3,) and q.faces_per_component == (3,)
    assert "genus per component (closed)   -" in str(q)
    flipped = TET_F.copy()
    flipped[0] = flipped[0, ::-1]
    q = mesh_quality(Mesh(TET_V, flipped))
    assert q.inconsistent_edges == 3 and not q.consistently_oriented and q.watertight
    q = mesh_quality(Mesh(TET_V, TET_F[:, ::-1]))
    assert q.consistently_oriented and not q.outward


def test_non_manifold_edge_and_vertex():
    # three triangles on edge 0-1
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], dtype=float)
    q = mesh_quality(Mesh(v, [[0, 1, 2], [1, 0, 3], [0, 1, 4]]))
    assert q.non_manifold_edges == 1 and not q.manifold and not q.watertight
    # two tetrahedra sharing only vertex 0: a bow-tie vertex, every edge fine
    v2 = np.vstack([TET_V, -TET_V[1:]])
    f2 = np.vstack([TET_F, [[0, 5, 4], [0, 4, 6], [0, 6, 5], [4, 5, 6]]])
    q = mesh_quality(Mesh(v2, f2))
    assert q.non_manifold_edges == 0 and q.non_manifold_vertices == 1 and q.boundary_edges == 0
    assert not q.manifold


def test_components_euler_and_genus_match_trimesh():
    a = trimesh.creation.icosphere(2)
    b = trimesh.creation.torus(3.0, 1.0)
    b.apply_translation([10, 0, 0])
    both = trimesh.util.concatenate([a, b])
    m = Mesh(both.vertices, both.faces, both.vertex_normals)
    q = mesh_quality(m)
    assert q.components == 2
    assert q.euler == both.euler_number == 2
    assert sorted(q.euler_per_component) == [0, 2]
    assert sorted(q.genus_per_component) == [0.0, 1.0]
    assert sum(q.signed_volume_per_component) == pytest.approx(both.volume)
    assert q.watertight and q.outward and q.manifold
    assert q.max_normal_deviation < 30


def test_degenerate_faces_and_report_text():
    v = np.vstack([TET_V, [[2, 0, 0]]])
    q = mesh_quality(Mesh(v, np.vstack([TET_F, [[0, 1, 4]], [[1, 1, 2]]])))
    assert q.degenerate_faces == 2
    text = str(mesh_quality(Mesh(TET_V, TET_F)))
    for word in ("boundary edges", "non-manifold edges", "components", "Euler",
                 "genus per component", "watertight"):
        assert word in text
    d = mesh_quality(Mesh(TET_V, TET_F)).as_dict()
    assert d["watertight"] is True and d["euler"] == 2


def test_empty_mesh():
    q = mesh_quality(Mesh(np.zeros((0, 3)), np.zeros((0, 3), dtype=int)))
    assert q.faces == 0 and q.components == 0 and not q.watertight


def test_pinched_vertices_keep_an_integer_genus():
    v2 = np.vstack([TET_V, -TET_V[1:]])                      # two tetrahedra, vertex 0 shared
    f2 = np.vstack([TET_F, [[0, 5, 4], [0, 4, 6], [0, 6, 5], [4, 5, 6]]])
    q = mesh_quality(Mesh(v2, f2))
    assert q.components == 2 and q.genus_per_component == (0.0, 0.0)
    assert q.euler == 3 and q.euler_per_component == (2, 2)  # V - E + F, and per piece
    ico = trimesh.creation.icosphere(1)
    far = int(np.argmax(np.linalg.norm(ico.vertices - ico.vertices[0], axis=1)))
    faces = np.where(ico.faces == far, 0, ico.faces)         # the far vertex merged into 0
    q = mesh_quality(Mesh(ico.vertices, faces))
    assert q.non_manifold_vertices == 1 and q.components == 1 and q.watertight
    assert q.euler_per_component == (2,) and q.genus_per_component == (0.0,)


def test_open_pieces_touching_at_a_vertex_have_no_genus_and_a_loop_each():
    # two triangles sharing only vertex 0 (a bowtie): two pieces, one boundary loop
    # through the shared vertex that bounds both (face000's scan printed genus 0.5 here)
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [-1, 0, 0], [-1, -1, 0]], dtype=float)
    q = mesh_quality(Mesh(v, np.array([[0, 1, 2], [0, 3, 4]])))
    assert q.components == 2 and q.boundary_edges_per_component == (3, 3)
    assert q.boundary_loops == 1 and q.boundary_loops_per_component == (1, 1)
    assert all(np.isnan(g) for g in q.genus_per_component)
    # beside a closed tetrahedron, only the tetrahedron has a genus
    far = v + 10.0
    q = mesh_quality(Mesh(np.vstack([TET_V, far]),
                          np.vstack([TET_F, np.array([[0, 1, 2], [0, 3, 4]]) + len(TET_V)])))
    got = dict(zip(q.boundary_edges_per_component, q.genus_per_component))
    assert q.components == 3 and got[0] == 0.0 and np.isnan(got[3])
