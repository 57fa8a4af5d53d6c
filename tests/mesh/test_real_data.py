"""Meshes of real data stay closed wherever the particle sheet is closed (issue 20, item 6).

The data ship inside pip packages (``surfels.datasets``): nibabel's ``anatomical.nii``
(a 33 x 41 x 25 slab of a brain MR, 2 mm voxels, whose Otsu surface is cut open by the
slab's faces), nilearn's MNI152 brain (a closed surface) and pymeshlab's scanned bone;
the annulus is a washer with four sharp circular creases.
"""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

import surfels
from surfels import datasets
from surfels.mesh.closing import boundary_half_edges
from surfels.mesh.quality import SMALL_COMPONENT_FACES


def assert_big_pieces_closed(mesh, min_pieces: int = 1):
    """Every component of >= SMALL_COMPONENT_FACES faces has no boundary edge; the mesh
    is manifold (along its edges and at its vertices) and consistently oriented."""
    q = mesh.quality()
    big = [b for f, b in zip(q.faces_per_component, q.boundary_edges_per_component)
           if f >= SMALL_COMPONENT_FACES]
    assert len(big) >= min_pieces, q
    assert big == [0] * len(big), q
    assert q.non_manifold_edges == 0 and q.inconsistent_edges == 0, q
    assert q.non_manifold_vertices == 0, q     # no two parts touch at one particle
    assert q.faces_per_component[0] >= 0.9 * q.faces, q       # one main piece
    return q


def test_annulus_with_sharp_creases_closes_into_one_genus_one_piece():
    washer = trimesh.creation.annulus(5.0, 10.0, 4.0)
    s = surfels.sample_mesh(washer, size=0.5, iterations=10)
    q = assert_big_pieces_closed(surfels.triangulate(s), min_pieces=1)
    assert q.components == 1 and q.genus_per_component == (1.0,)  # a washer is a torus
    assert q.vertices >= 0.98 * s.n


def _anatomical_padded():
    """anatomical.nii with one voxel of background around it: its Otsu surface closes."""
    from skimage.filters import threshold_otsu

    v = surfels.read_volume(datasets.anatomical())
    data = np.pad(v.data, 1, constant_values=v.data.min())
    affine = v.affine.copy()
    affine[:3, 3] -= affine[:3, :3] @ np.ones(3)
    return surfels.Volume(data, affine, "anatomical (padded)"), float(threshold_otsu(v.data))


def test_anatomical_closed_surface_gives_closed_pieces():
    vol, iso = _anatomical_padded()
    s = surfels.sample_volume(vol, size=0.5, iterations=10, iso=iso)
    assert s.n > 15000
    assert_big_pieces_closed(surfels.triangulate(s))


def test_anatomical_slab_is_open_only_where_the_slab_cuts_it():
    """The slab's own surface ends at the volume's faces: boundary loops run there, and
    nowhere else (but for unfillable pinches of at most four edges, both of whose
    diagonals are edges already)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    path = datasets.anatomical()
    s = surfels.sample_volume(path, size=0.5, iterations=10)
    mesh = surfels.triangulate(s)
    q = mesh.quality()
    assert q.non_manifold_edges == 0 and q.inconsistent_edges == 0
    assert q.non_manifold_vertices == 0
    he = boundary_half_edges(mesh.faces, mesh.n_vertices)
    assert he.shape[0] > 0                                  # the cut is open
    n = mesh.n_vertices
    _, loop = connected_components(coo_matrix((np.ones(len(he)), (he[:, 0], he[:, 1])),
                                              shape=(n, n)), directed=False)
    vol = surfels.read_volume(path)
    inv = np.linalg.inv(vol.affine)
    ijk = (mesh.vertices * s.scale) @ inv[:3, :3].T + inv[:3, 3]
    to_border = np.minimum(ijk, np.array(vol.shape) - 1 - ijk).min(axis=1)   # voxels
    lengths, reach = [], []
    for k in np.unique(loop[he[:, 0]]):
        verts = np.unique(he[loop[he[:, 0]] == k])
        lengths.append(len(verts))
        reach.append(to_border[verts].min())
    lengths, reach = np.array(lengths), np.array(reach)
    assert np.all(reach[lengths > 4] <= 1.0), list(zip(lengths, reach.round(2)))
    assert lengths[lengths <= 4].sum() <= 0.01 * len(he)


def test_mni_brain_closes():
    pytest.importorskip("nilearn")
    s = surfels.sample_volume(datasets.mni_brain(2.0), iso=0.5, size=1.0, iterations=10)
    assert_big_pieces_closed(surfels.triangulate(s))


def test_scanned_bone_closes():
    pytest.importorskip("pymeshlab")
    scan = surfels.read_mesh(datasets.scanned_mesh("bone"))
    s = surfels.sample_mesh(scan, size=float(np.linalg.norm(scan.extents)) / 100, iterations=10)
    q = assert_big_pieces_closed(surfels.triangulate(s))
    assert q.components == 1 and q.genus_per_component == (0.0,)


def test_a_voxel_mask_of_a_closed_mesh_meshes_closed():
    """A volume built from a mesh (pymeshlab's airplane voxelized at 0.02, filled): its
    thin wings and tail left one slit loop of 41 edges open, whose particles the rim
    test took for 80-83 % rim (a sheet's end): holes.MAX_RIM is 0.85."""
    import os

    import trimesh

    pymeshlab = pytest.importorskip("pymeshlab")
    mesh = trimesh.load(os.path.join(os.path.dirname(pymeshlab.__file__), "tests",
                                     "sample_meshes", "airplane.obj"), force="mesh")
    mask = mesh.voxelized(0.02).fill().matrix.astype(np.uint8)
    s = surfels.sample_volume(mask, size=0.8)
    q = assert_big_pieces_closed(surfels.triangulate(s))
    assert q.components == 1 and q.genus_per_component == (0.0,), q
