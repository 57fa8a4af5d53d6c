"""The z-buffer renderer: coverage, hiding, silhouettes, two-sided shading, meshes."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

import surfels
from surfels.render import Camera, render_buffers, render_frame
from surfels.render.frame import DEFAULT_BACK_COLOR, DEFAULT_LIGHT, OCTAGON_AREA

W, H = 160, 120


def top_camera(height=5.0, projection="orthographic", dist=20.0):
    """Looking straight down -z at the origin, +x right, +y up on screen."""
    cam = Camera(eye=(0, 0, dist), target=(0, 0, 0), up=(0, 1, 0), projection=projection)
    cam.ortho_height = height
    return cam


def disc(pos=(0, 0, 0), normal=(0, 0, 1), size=1.0):
    return surfels.particle(pos, normal, size)


@pytest.mark.parametrize("size", [0.5, 1.0, 2.0])
def test_facing_disc_covers_its_projected_area(size):
    cam = top_camera(height=4.0)
    res = render_buffers(disc(size=size), cam, (W, H))
    px_per_unit = H / 2 / 4.0
    r = surfels.radius(size) * px_per_unit
    expected = OCTAGON_AREA * r * r
    covered = np.count_nonzero(res.kind == 1)
    assert covered == pytest.approx(expected, rel=0.05)
    # and the image shows it: the pixels differ from the white background there
    assert np.count_nonzero(np.any(res.image != 255, axis=2)) == covered


@pytest.mark.parametrize("tilt", [0.0, 40.0, 70.0])
def test_tilted_disc_area_shrinks_with_cos(tilt):
    t = np.radians(tilt)
    cam = top_camera(height=2.0)
    res = render_buffers(disc(normal=(np.sin(t), 0, np.cos(t)), size=1.0), cam, (320, 240))
    r = surfels.radius(1.0) * 240 / 2 / 2.0
    expected = OCTAGON_AREA * r * r * np.cos(t)
    assert np.count_nonzero(res.kind == 1) == pytest.approx(expected, rel=0.05)


def test_perspective_disc_area_follows_distance():
    for dist in (10.0, 20.0):
        cam = top_camera(projection="perspective", dist=dist)
        res = render_buffers(disc(size=1.0), cam, (W, H))
        r = surfels.radius(1.0) * cam.focal(H) / dist
        assert np.count_nonzero(res.kind == 1) == pytest.approx(OCTAGON_AREA * r * r, rel=0.05)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("near_first", [True, False])
def test_near_disc_hides_far_disc(projection, near_first):
    near = disc((0.0, 0.0, 1.0), size=1.0)
    far = disc((0.2, 0.1, -1.0), size=1.5)
    systems = [near, far] if near_first else [far, near]
    cam = top_camera(projection=projection)
    res = render_buffers(systems, cam, (W, H), color="system")
    near_idx = 0 if near_first else 1
    inside_near = res.index == near_idx
    # wherever both discs project, the near one (larger z, closer to the eye) wins
    assert np.count_nonzero(inside_near) > 100
    assert np.all(res.depth[inside_near] == pytest.approx(cam.distance - 1.0, abs=1e-6))
    # the far disc still shows around the near one, farther away
    far_px = res.index == 1 - near_idx
    assert np.count_nonzero(far_px) > 50
    assert np.all(res.depth[far_px] > res.depth[inside_near].max())
    # the center pixel has the near disc's color (tab10 color of its system index)
    colors = surfels.render.particle_colors(systems)
    cy, cx = H // 2, W // 2
    assert res.index[cy, cx] == near_idx
    c_near = res.image[cy, cx].astype(float)
    c_far = res.image[far_px][0].astype(float)
    hue_near = colors[near_idx][0] / colors[near_idx][0].sum()
    assert np.allclose(c_near / c_near.sum(), hue_near, atol=0.02)
    assert not np.allclose(c_near / c_near.sum(), c_far / c_far.sum(), atol=0.02)


def _silhouette(res):
    return ndimage.binary_fill_holes(res.kind > 0)


def _boundary_radii(mask, center):
    edge = mask & ~ndimage.binary_erosion(mask)
    yy, xx = np.nonzero(edge)
    return np.hypot(xx + 0.5 - center[0], yy + 0.5 - center[1])


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_sphere_silhouette_is_a_circle_of_its_projected_radius(projection):
    R = 10.0
    sph = surfels.sphere(R, size=0.5)
    size = (240, 200)
    cam = Camera.from_view(20, 30, projection=projection).fit(sph.positions, sph.radii,
                                                             aspect=1.2)
    res = render_buffers(sph, cam, size)
    if projection == "orthographic":
        r_px = R * cam.scale(size[1])
    else:  # a sphere at distance D subtends asin(R / D)
        r_px = cam.focal(size[1]) * R / np.sqrt(cam.distance ** 2 - R ** 2)
    center = cam.project(np.zeros((1, 3)), size)[0, :2]
    mask = _silhouette(res)
    radii = _boundary_radii(mask, center)
    assert r_px > 60
    assert np.all(np.abs(radii - r_px) <= 2.0), (radii.min(), radii.max(), r_px)
    assert np.sqrt(mask.sum() / np.pi) == pytest.approx(r_px, abs=1.0)


def test_mesh_sphere_and_particle_sphere_agree_on_the_silhouette():
    R = 10.0
    sph = surfels.sphere(R, size=0.5)
    ico = trimesh.creation.icosphere(subdivisions=4, radius=R)
    size = (200, 160)
    cam = Camera.from_view(35, 20).fit(sph.positions, sph.radii, aspect=size[0] / size[1])
    a = _silhouette(render_buffers(sph, cam, size))
    b = _silhouette(render_buffers(None, cam, size, mesh=ico))
    iou = np.count_nonzero(a & b) / np.count_nonzero(a | b)
    assert iou > 0.95
    # and a particle sphere of another radius does not
    c = _silhouette(render_buffers(surfels.sphere(0.8 * R, size=0.5), cam, size))
    assert np.count_nonzero(c & b) / np.count_nonzero(c | b) < 0.8


def _expected_shade(albedo, normal_seen, back):
    light = np.asarray(DEFAULT_LIGHT) / np.linalg.norm(DEFAULT_LIGHT)
    alb = np.asarray(albedo, float)
    if back:
        alb = 0.35 * alb + 0.65 * np.asarray(DEFAULT_BACK_COLOR)
    return np.clip(alb * (0.3 + 0.7 * max(0.0, float(np.dot(normal_seen, light)))), 0, 1)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_back_faces_are_shaded_as_back_faces(projection):
    cam = top_camera(projection=projection)
    albedo = (0.2, 0.6, 0.9)
    n = np.array([0.3, -0.2, 1.0]) / np.linalg.norm([0.3, -0.2, 1.0])
    front = render_buffers(disc(normal=n), cam, (W, H), color=albedo)
    back = render_buffers(disc(normal=-n), cam, (W, H), color=albedo)
    # two-sided: the disc shows from behind too, with the same footprint
    assert np.array_equal(front.kind, back.kind)
    cy, cx = H // 2, W // 2
    # camera space of this camera: x = world x, y = world y, z = -world z
    n_cam = n * [1, 1, -1]
    f_rgb = front.image[cy, cx] / 255.0
    b_rgb = back.image[cy, cx] / 255.0
    assert np.allclose(f_rgb, _expected_shade(albedo, n_cam, back=False), atol=1 / 255)
    # seen from behind: lit through the flipped normal (the side facing the eye, the
    # same as the front disc's) and tinted to the back color
    assert np.allclose(b_rgb, _expected_shade(albedo, n_cam, back=True), atol=1 / 255)
    assert b_rgb[0] > b_rgb[2] and f_rgb[2] > f_rgb[0]


def test_mesh_inside_is_shaded_as_back_face():
    ico = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    bowl = trimesh.Trimesh(ico.vertices, ico.faces[ico.triangles_center[:, 2] < 1.0])
    cam = top_camera(height=6.0, projection="perspective", dist=30.0)
    res = render_buffers(None, cam, (W, H), mesh=bowl, mesh_color=(0.8, 0.8, 0.8))
    cy, cx = H // 2, W // 2
    assert res.kind[cy, cx] == 2
    # looking into the bowl we see the inside of the bottom: a back face, whose normal
    # seen (flipped, pointing up at us) is camera -z
    rgb = res.image[cy, cx] / 255.0
    assert np.allclose(rgb, _expected_shade((0.8, 0.8, 0.8), (0, 0, -1), back=True), atol=0.02)
    # the same bowl from below shows its outside: front faces
    under = Camera(eye=(0, 0, -30), target=(0, 0, 0), up=(0, 1, 0))
    res = render_buffers(None, under, (W, H), mesh=bowl, mesh_color=(0.8, 0.8, 0.8))
    rgb = res.image[cy, cx] / 255.0
    assert np.allclose(rgb, _expected_shade((0.8, 0.8, 0.8), (0, 0, -1), back=False), atol=0.02)


def test_mesh_and_discs_share_the_depth_buffer():
    plane = (np.array([[-9, -9, 0], [9, -9, 0], [9, 9, 0], [-9, 9, 0]], float),
             np.array([[0, 1, 2], [0, 2, 3]]))
    cam = top_camera()
    above = render_buffers(disc((0, 0, 0.5)), cam, (W, H), mesh=plane)
    below = render_buffers(disc((0, 0, -0.5)), cam, (W, H), mesh=plane)
    assert above.kind[H // 2, W // 2] == 1
    assert below.kind[H // 2, W // 2] == 2
    assert np.all(below.kind == 2)  # the plane fills the view and hides the disc


def test_wireframe_and_both_modes():
    ico = trimesh.creation.icosphere(subdivisions=1, radius=5.0)
    cam = Camera.from_view().fit(ico.vertices, aspect=W / H)
    wire_rgb = np.array([0, 0, 0])
    shaded = render_frame(None, cam, (W, H), mesh=ico, mesh_mode="shaded")
    wire = render_frame(None, cam, (W, H), mesh=ico, mesh_mode="wireframe",
                        wire_color=(0, 0, 0))
    both = render_frame(None, cam, (W, H), mesh=ico, mesh_mode="both", wire_color=(0, 0, 0))
    is_wire = np.all(wire == wire_rgb, axis=2)
    is_bg = np.all(wire == 255, axis=2)
    assert 0.02 < is_wire.mean() < 0.5
    assert np.all(is_wire | is_bg)  # wireframe: lines on background only
    assert not np.any(np.all(shaded == wire_rgb, axis=2))
    # both: the lines where the wireframe has them, shading elsewhere on the mesh
    assert np.array_equal(np.all(both == wire_rgb, axis=2), is_wire)
    on_mesh = ~np.all(shaded == 255, axis=2)
    assert np.array_equal(both[on_mesh & ~is_wire], shaded[on_mesh & ~is_wire])


def test_supersampling_antialiases_edges_and_keeps_coverage():
    cam = top_camera(height=4.0)
    d = disc(normal=(0.2, 0.1, 1.0), size=1.0)  # edges not aligned with the pixel grid
    one = render_buffers(d, cam, (W, H), color=(0, 0, 0), ambient=1.0, diffuse=0.0)
    four = render_buffers(d, cam, (W, H), color=(0, 0, 0), ambient=1.0, diffuse=0.0,
                          supersample=4)
    assert four.depth.shape == (4 * H, 4 * W)
    assert set(np.unique(one.image)) <= {0, 255}
    assert len(np.unique(four.image)) > 5  # intermediate gray on the edge
    cov1 = (255 - one.image[..., 0].astype(float)).sum() / 255
    cov4 = (255 - four.image[..., 0].astype(float)).sum() / 255
    assert cov4 == pytest.approx(cov1, rel=0.05)


def test_default_camera_frames_the_scene():
    sph = surfels.sphere(3.0, center=(10, 20, -5))
    res = render_buffers(sph, None, (W, H))
    mask = res.kind > 0
    ys, xs = np.nonzero(mask)
    assert xs.min() > 0 and ys.min() > 0 and xs.max() < W - 1 and ys.max() < H - 1
    assert mask.mean() > 0.2


def test_particles_flag_and_empty_scene():
    sph = surfels.sphere(3.0)
    img = render_frame(sph, particles=False, size=(32, 24))
    assert np.all(img == 255)
    img = render_frame(surfels.ParticleSystem.empty(), size=(32, 24), background=(0, 0, 0))
    assert img.shape == (24, 32, 3) and np.all(img == 0)


@pytest.mark.parametrize("kw", [{"size": (0, 10)}, {"size": "10by10"}, {"supersample": 0},
                                {"mesh_mode": "dots"}, {"color": "temperature"},
                                {"color": (2.0, 0, 0)}, {"ambient": -1},
                                {"mesh": (np.zeros((3, 3)), np.array([[0, 1, 5]]))},
                                {"camera": "front"}, {"disc_scale": 0.0}])
def test_bad_render_arguments_raise(kw):
    with pytest.raises(surfels.ValidationError):
        render_frame(surfels.sphere(2.0), **kw)


def test_particles_are_drawn_in_world_units_like_their_meshes():
    sph = surfels.sphere(10.0, size=0.5)
    scaled = sph.copy()
    scaled.positions = scaled.positions / 4.0
    scaled.sizes = scaled.sizes / 4.0
    scaled.scale = 4.0  # the same sphere in world units
    cam = Camera.from_view(10, 10).fit(sph.positions, sph.radii, aspect=1.0)
    a = render_buffers(sph, cam, (80, 80)).kind > 0
    b = render_buffers(scaled, cam, (80, 80)).kind > 0
    assert np.count_nonzero(a ^ b) <= 0.01 * np.count_nonzero(a)


def test_a_triangulated_system_lines_up_with_its_particles_at_any_scale():
    from surfels.mesh import triangulate

    sph = surfels.sphere(5.0, size=0.5)
    sph.positions = sph.positions / 3.0
    sph.sizes = sph.sizes / 3.0
    sph.scale = 3.0
    mesh = triangulate(sph)
    cam = Camera.from_view(10, 10).fit(sph.positions * 3.0, sph.radii * 3.0, aspect=1.0)
    a = _silhouette(render_buffers(sph, cam, (80, 80)))
    b = _silhouette(render_buffers(None, cam, (80, 80), mesh=mesh))
    assert np.count_nonzero(a & b) / np.count_nonzero(a | b) > 0.9


def test_smooth_and_flat_meshes_together():
    ico = trimesh.creation.icosphere(2, radius=3.0)
    flat = (ico.vertices + [8.0, 0, 0], ico.faces)
    smooth = (ico.vertices, ico.faces, ico.vertex_normals)
    cam = Camera.from_view(0, 0).fit(np.concatenate([ico.vertices, flat[0]]), aspect=2.0)
    both = render_buffers(None, cam, (160, 80), mesh=[smooth, flat])
    alone_s = render_buffers(None, cam, (160, 80), mesh=smooth)
    alone_f = render_buffers(None, cam, (160, 80), mesh=[flat])
    s_px, f_px = alone_s.kind > 0, alone_f.kind > 0
    assert np.array_equal(both.image[s_px], alone_s.image[s_px])
    assert np.array_equal(both.image[f_px], alone_f.image[f_px])
    # flat shading shows facets: fewer distinct colors than smooth shading
    n_s = len(np.unique(alone_s.image[s_px], axis=0))
    n_f = len(np.unique(alone_f.image[f_px], axis=0))
    assert n_f < n_s
