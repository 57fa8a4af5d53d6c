"""``surfels render``: files and patterns in, PNG / GIF / MP4 out."""

import imageio.v3 as iio
import numpy as np
import pytest
import trimesh
from typer.testing import CliRunner

import surfels
from surfels.cli import app

runner = CliRunner()


@pytest.fixture
def frames(tmp_path):
    for k in range(5):
        s = surfels.sphere(3.0)
        s.translate([k * 1.0, 0, 0])
        surfels.save(s, tmp_path / f"base_{k}.ply")
    return tmp_path


def test_render_one_png_of_particles_and_a_mesh(frames):
    trimesh.creation.torus(6.0, 1.5).export(frames / "torus.obj")
    out = frames / "pic.png"
    r = runner.invoke(app, ["render", str(frames / "base_0.ply"), str(frames / "torus.obj"),
                            "--out", str(out), "--size", "120x90", "--view", "20,40"])
    assert r.exit_code == 0, r.output
    img = iio.imread(out)
    assert img.shape == (90, 120, 3)
    assert "wrote" in r.output and "particles" in r.output
    # both are drawn: the torus is gray, the sphere blue (system 0)
    blue = (img[..., 2].astype(int) - img[..., 0] > 40)
    gray = (np.abs(img[..., 0].astype(int) - img[..., 2]) < 12) & (img[..., 0] < 240)
    assert blue.sum() > 100 and gray.sum() > 100


def test_render_pattern_to_mp4(frames):
    out = frames / "base.mp4"
    r = runner.invoke(app, ["render", str(frames / "base_*.ply"), "--out", str(out),
                            "--size", "64x48", "--fps", "12"])
    assert r.exit_code == 0, r.output
    import imageio.v2 as iio2

    reader = iio2.get_reader(str(out), format="FFMPEG")
    got = [np.asarray(f) for f in reader]
    reader.close()
    assert len(got) == 5 and got[0].shape == (48, 64, 3)


def test_render_pattern_to_png_sequence(frames):
    r = runner.invoke(app, ["render", str(frames / "base_*.ply"), "--out",
                            str(frames / "seq.png"), "--size", "32x24", "--color", "curvature"])
    assert r.exit_code == 0, r.output
    assert sorted(p.name for p in frames.glob("seq_*.png")) == [f"seq_{k:04d}.png"
                                                               for k in range(5)]


@pytest.mark.parametrize("args, message", [
    (["missing.ply", "--out", "x.png"], "no such file"),
    (["{d}/base_0.ply", "--out", "{d}/x.jpg"], ".png, .gif or .mp4"),
    (["{d}/base_0.ply", "--out", "{d}/x.png", "--size", "12"], "WxH"),
    (["{d}/base_0.ply", "--out", "{d}/x.png", "--color", "heat"], "unknown color"),
    (["{d}/nomatch_*.ply", "--out", "{d}/x.gif"], "no file matches"),
])
def test_render_errors_are_reported(frames, args, message):
    args = [a.format(d=frames) for a in args]
    r = runner.invoke(app, ["render"] + args)
    assert r.exit_code != 0
    assert message in r.output
    assert not (frames / "x.png").exists()
