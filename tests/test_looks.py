"""Sampling keeps the look (issue 23): texture, vertex and face colors of meshes; volume
intensities through colormaps, label and RGB volumes."""

import numpy as np
import pytest

import surfels as sf
from surfels.looks import (closest_on_mesh, mesh_colors, paint_from_volume,
                           rgb_volume_colors)

RED, BLUE = np.array([230, 40, 20]), np.array([20, 60, 220])


def checker_plane(cells=8, px=16):
    """An 8 x 8 plane (z = 0) textured with a cells x cells checkerboard: cell (i, j)
    (i along x, j along y) is RED when i + j is even."""
    import trimesh
    from PIL import Image

    row, col = np.indices((cells * px, cells * px)) // px
    i, j = col, cells - 1 - row  # image rows run down, v up
    img = np.where(((i + j) % 2 == 0)[..., None], RED, BLUE).astype(np.uint8)
    verts = np.array([[0, 0, 0], [8, 0, 0], [8, 8, 0], [0, 8, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    vis = trimesh.visual.TextureVisuals(uv=verts[:, :2] / 8.0, image=Image.fromarray(img))
    return trimesh.Trimesh(verts, faces, visual=vis, process=False)


def test_textured_checkerboard_colors_match_the_texture_away_from_edges():
    s = sf.sample_mesh(checker_plane(), size=0.1, iterations=5)
    assert s.colors is not None and s.colors.shape == (s.n, 3)
    w = s.positions * s.scale
    fx, fy = w[:, 0] % 1.0, w[:, 1] % 1.0
    away = (np.minimum(fx, 1 - fx) > 0.15) & (np.minimum(fy, 1 - fy) > 0.15)
    away &= (w[:, 0] > 0) & (w[:, 0] < 8) & (w[:, 1] > 0) & (w[:, 1] < 8)
    assert away.sum() > 0.4 * s.n
    even = (np.floor(w[:, 0]) + np.floor(w[:, 1])) % 2 == 0
    want = np.where(even[:, None], RED, BLUE) / 255.0
    mae = np.abs(s.colors[away] - want[away]).mean()
    assert mae <= 8 / 255, mae
    # both colors appear in about equal numbers: the lookup is not one constant
    assert 0.35 < even[away].mean() < 0.65


def test_vertex_colors_are_interpolated_barycentrically():
    import trimesh

    mesh = trimesh.creation.box((4, 4, 4)).subdivide().subdivide()
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    ramp = (mesh.vertices[:, 0] + 2) / 4  # linear in x: interpolation is exact
    mesh.visual.vertex_colors = np.c_[np.rint(ramp * 255), np.zeros((len(ramp), 2)),
                                      np.full(len(ramp), 255)].astype(np.uint8)
    rng = np.random.default_rng(2)
    pts, _ = trimesh.sample.sample_surface(mesh, 500, seed=1)
    pts = pts + rng.normal(scale=0.05, size=pts.shape)  # off the surface a little
    cols = mesh_colors(mesh, pts)
    closest, _ = closest_on_mesh(mesh, pts)
    np.testing.assert_allclose(cols[:, 0], (closest[:, 0] + 2) / 4, atol=1.5 / 255)
    assert np.all(cols[:, 1:] == 0)


def test_closest_on_mesh_agrees_with_brute_force():
    import trimesh

    mesh = trimesh.creation.icosphere(2)
    pts = np.random.default_rng(0).normal(size=(200, 3)) * 1.3
    q, f = closest_on_mesh(mesh, pts)
    tris = mesh.triangles
    allq = trimesh.triangles.closest_point(np.repeat(tris, len(pts), 0),
                                           np.tile(pts, (len(tris), 1))).reshape(len(tris),
                                                                                 len(pts), 3)
    best = np.min(np.linalg.norm(allq - pts, axis=2), axis=0)
    np.testing.assert_allclose(np.linalg.norm(q - pts, axis=1), best, atol=1e-9)
    assert np.all((0 <= f) & (f < len(tris)))


def test_mesh_without_colors_gives_none_and_particles_without_colors():
    import trimesh

    mesh = trimesh.creation.icosphere(1)
    assert mesh_colors(mesh, mesh.vertices) is None
    s = sf.sample_mesh(mesh, size=0.3, iterations=0)
    assert s.colors is None


def _ball(n=24):
    g = np.indices((n, n, n)).transpose(1, 2, 3, 0) - (n - 1) / 2
    r = np.linalg.norm(g, axis=3)
    return g, r


def test_volume_intensity_through_a_colormap_and_labels():
    from surfels.io.volumes import Volume
    from surfels.render.colors import named_colormap

    g, r = _ball()
    shape = Volume((r < 8).astype(float), np.eye(4))
    s = sf.sample_volume(shape, size=1.0, iterations=0)
    inten = Volume(g[..., 0] + 12.0, np.eye(4))  # a ramp along i: i + 0.5
    paint_from_volume(s, inten, "gray", vrange=(0, 24))
    w = s.positions * s.scale - 0.5 * s.normals
    np.testing.assert_allclose(s.attributes["intensity"], w[:, 0] + 0.5, atol=1e-6)
    np.testing.assert_allclose(s.colors[:, 0], np.clip((w[:, 0] + 0.5) / 24, 0, 1), atol=1e-6)
    label = Volume(np.where(g[..., 2] > 0, 3.0, 1.0), np.eye(4))
    t = paint_from_volume(s.copy(), label, labels=True)
    assert set(np.unique(t.attributes["label"])) == {1.0, 3.0}
    np.testing.assert_allclose(t.colors, named_colormap(t.attributes["label"], "labels"))
    with pytest.raises(sf.ValidationError, match="colormap"):
        paint_from_volume(s.copy(), inten, "nonesuch")


def test_rgb_volume_colors_nearest_voxel():
    rgb = np.zeros((4, 4, 4, 3), np.uint8)
    rgb[2:, ..., 0] = 255
    cols = rgb_volume_colors(rgb, np.eye(4), [[3.0, 1, 1], [0.2, 1, 1]])
    assert cols.tolist() == [[1.0, 0, 0], [0, 0, 0]]
    with pytest.raises(sf.ValidationError, match="shape"):
        rgb_volume_colors(rgb[..., 0], np.eye(4), [[0, 0, 0]])


def test_surfels_sample_keeps_a_textured_obj_look_and_colors_volumes(tmp_path):
    from typer.testing import CliRunner

    from surfels.cli import app

    checker_plane().export(tmp_path / "c.obj")  # writes c.obj, material.mtl, a PNG
    res = CliRunner().invoke(app, ["sample", str(tmp_path / "c.obj"), str(tmp_path / "c.ply"),
                                   "-s", "0.2", "-k", "2", "-q"])
    assert res.exit_code == 0, res.output
    assert "with colors" in res.output
    s = sf.load(tmp_path / "c.ply")
    w = s.positions * s.scale
    even = (np.floor(w[:, 0]) + np.floor(w[:, 1])) % 2 == 0
    fx, fy = w[:, 0] % 1.0, w[:, 1] % 1.0
    away = (np.minimum(fx, 1 - fx) > 0.15) & (np.minimum(fy, 1 - fy) > 0.15)
    want = np.where(even[:, None], RED, BLUE)
    assert np.abs(np.rint(s.colors * 255) - want)[away].mean() <= 8
    g, r = _ball()
    np.save(tmp_path / "ball.npy", (r < 8).astype(np.float32))
    np.save(tmp_path / "lab.npy", np.where(g[..., 2] > 0, 2.0, 1.0))
    res = CliRunner().invoke(app, ["sample", str(tmp_path / "ball.npy"), str(tmp_path / "b.ply"),
                                   "-k", "0", "-q", "--color-volume", str(tmp_path / "lab.npy"),
                                   "--labels"])
    assert res.exit_code == 0, res.output
    b = sf.load(tmp_path / "b.ply")
    z = b.positions[:, 2] * b.scale - 0.5 * b.normals[:, 2]  # where the label was read
    top, bottom = z > 11.55, z < 11.45
    assert set(b.attributes["label"][top]) == {2.0} and set(b.attributes["label"][bottom]) == {1.0}
    assert len(np.unique(b.colors, axis=0)) == 2
    res = CliRunner().invoke(app, ["sample", str(tmp_path / "c.obj"), str(tmp_path / "x.ply"),
                                   "--colormap", "hot"])
    assert res.exit_code != 0 and "volumes only" in res.output
