"""Animations: one fitted camera, PNG sequences, GIF and MP4 read back."""

import imageio.v3 as iio
import numpy as np
import pytest

import surfels
from surfels.render import render_animation, visualize
from surfels.render.animate import expand_inputs, fit_camera, load_frames


def moving_spheres(n=6):
    frames = []
    for k in range(n):
        s = surfels.sphere(3.0)
        s.translate([2.0 * k, 0.0, 0.0])
        frames.append(s)
    return frames


def _mask(img):
    return np.any(img < 250, axis=2)


def test_one_camera_for_all_frames_so_the_object_does_not_jump(tmp_path):
    frames = moving_spheres(6)
    paths = render_animation(frames, tmp_path / "f.png", size=(96, 64),
                             projection="orthographic", view=(0, 0))
    assert [p.name for p in paths] == [f"f_{k:04d}.png" for k in range(6)]
    imgs = [iio.imread(p) for p in paths]
    cx = [np.nonzero(_mask(im))[1].mean() for im in imgs]
    area = [_mask(im).sum() for im in imgs]
    # the sphere moves steadily right by the same step, and keeps its size on screen
    steps = np.diff(cx)
    assert np.all(steps > 0)
    assert np.allclose(steps, steps.mean(), atol=1.0)
    assert np.ptp(area) <= 0.05 * np.mean(area)
    # and every frame fits: nothing touches the border
    for im in imgs:
        m = _mask(im)
        assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())


def test_mp4_reads_back_with_its_frame_count_and_size(tmp_path):
    out = render_animation(moving_spheres(7), tmp_path / "m.mp4", size=(80, 60), fps=10)
    frames = iio.imread(out, plugin="pyav") if _has_pyav() else _ffmpeg_frames(out)
    assert len(frames) == 7
    assert frames[0].shape == (60, 80, 3)
    # the content is the render, not a blank: the sphere is there
    assert _mask(frames[0]).mean() > 0.05


def _has_pyav():
    try:
        import av  # noqa: F401
    except ImportError:
        return False
    return True


def _ffmpeg_frames(path):
    import imageio.v2 as iio2

    reader = iio2.get_reader(str(path), format="FFMPEG")
    try:
        return [np.asarray(f) for f in reader]
    finally:
        reader.close()


def test_mp4_with_odd_size_is_padded_to_even(tmp_path):
    out = render_animation(moving_spheres(2), tmp_path / "odd.mp4", size=(41, 31))
    frames = _ffmpeg_frames(out)
    assert len(frames) == 2 and frames[0].shape == (32, 42, 3)


def test_gif_reads_back(tmp_path):
    out = render_animation(moving_spheres(4), tmp_path / "a.gif", size=(40, 30), fps=5)
    frames = iio.imread(out, index=None)
    assert frames.shape[:3] == (4, 30, 40)


def test_colormap_range_is_fixed_over_frames(tmp_path):
    # frame 0 holds sizes 1 and 2, frame 1 only the size-2 sheet, in the same place:
    # with one range for all frames the size-2 sheet keeps its color (a per-frame
    # range would map it to the bottom of the colormap in frame 1)
    a = surfels.plane(3, 3, size=1.0)
    b = surfels.plane(3, 3, size=2.0)
    b.translate([12.0, 0, 0])
    frame0 = [a, b]
    frame1 = [b.copy()]
    cam = fit_camera(load_frames([frame0]), (64, 48), view=(0, 90),
                     projection="orthographic")
    paths = render_animation([frame0, frame1], tmp_path / "c_{}.png", camera=cam,
                             size=(64, 48), color="size", ambient=1.0, diffuse=0.0)
    im0, im1 = (iio.imread(p) for p in paths)
    m1 = _mask(im1)
    assert m1.sum() > 50
    assert np.array_equal(im0[m1], im1[m1])
    top = np.rint(surfels.render.colors.colormap([1.0], 0, 1)[0] * 255)
    assert np.allclose(im1[m1][0], top, atol=1)


def test_frame_patterns_sort_naturally_and_visualize(tmp_path):
    for k, s in enumerate(moving_spheres(11)):
        surfels.save(s, tmp_path / f"base_{k}.ply")
    (tmp_path / "base_notes.ply").write_text("not a frame")
    files = expand_inputs(str(tmp_path / "base_[0-9]*.ply"))
    assert [f.name for f in files] == [f"base_{k}.ply" for k in range(11)]
    out = visualize(tmp_path / "base", size=(48, 32))
    assert out == tmp_path / "base.mp4"
    assert len(_ffmpeg_frames(out)) == 11
    with pytest.raises(surfels.FileFormatError):
        visualize(tmp_path / "nothing")


def test_a_folder_of_frames_is_its_ply_files_in_order_final_last(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    spheres = moving_spheres(11)
    for k in (0, 2, 10):
        surfels.save(spheres[k], d / f"frame_{k:d}.ply")
    surfels.save(spheres[10], d / "final.ply")
    (d / "notes.txt").write_text("not a frame")
    files = expand_inputs(d)
    assert [f.name for f in files] == ["frame_0.ply", "frame_2.ply", "frame_10.ply", "final.ply"]
    (tmp_path / "empty").mkdir()
    with pytest.raises(surfels.FileFormatError, match="no .ply files"):
        expand_inputs(tmp_path / "empty")


def test_meshes_as_frames_and_a_mesh_per_frame(tmp_path):
    import trimesh

    ico = trimesh.creation.icosphere(2, radius=3.0)
    ico.export(tmp_path / "s.obj")
    paths = render_animation([tmp_path / "s.obj", surfels.sphere(3.0)], tmp_path / "x.png",
                             size=(40, 30), mesh=[None, ico])
    assert len(paths) == 2 and all(p.exists() for p in paths)


def test_failed_animation_leaves_no_file(tmp_path):
    with pytest.raises(surfels.ValidationError):
        render_animation(moving_spheres(2), tmp_path / "bad.mp4", color="nonsense")
    with pytest.raises(surfels.ValidationError):
        render_animation(moving_spheres(2), tmp_path / "bad.avi")
    assert list(tmp_path.iterdir()) == []
