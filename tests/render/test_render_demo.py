"""``surfels demo``: the files it names exist, the MP4s read back with the right frames."""

import numpy as np
from typer.testing import CliRunner

from surfels.cli import app


def _frames(path):
    import imageio.v2 as iio2

    reader = iio2.get_reader(str(path), format="FFMPEG")
    try:
        return [np.asarray(f) for f in reader]
    finally:
        reader.close()


def test_demo_writes_frames_meshes_and_videos(tmp_path):
    out = tmp_path / "surfels-demo"
    r = CliRunner().invoke(app, ["demo", "--out", str(out), "--scale", "0.25",
                                 "--max-iterations", "60", "--every", "20", "--size", "64x48"])
    assert r.exit_code == 0, r.output
    for name in ("sphere_to_torus", "torus_to_two_spheres"):
        frames = sorted((out / name).glob("frame_*.ply"))
        assert len(frames) >= 2 and (out / name / "final.ply").exists()
        assert (out / f"{name}.obj").stat().st_size > 0
        video = _frames(out / f"{name}.mp4")
        assert len(video) == len(frames)
        assert video[0].shape == (48, 64, 3)
        assert name in r.output and "mean distance" in r.output
        assert str(out / f"{name}.mp4") in r.output.replace("\n", "")
