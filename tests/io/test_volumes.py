"""Volume readers: formats, affine/spacing, and clear errors on bad input."""

import numpy as np
import pytest

from surfels.errors import FileFormatError, SurfelsError, ValidationError
from surfels.io.volumes import Volume, check_volume_array, read_volume, spacing_affine


@pytest.fixture
def vol():
    rng = np.random.default_rng(0)
    return rng.normal(size=(5, 6, 7)).astype(np.float32)


def test_npy_round_trip(tmp_path, vol):
    np.save(tmp_path / "v.npy", vol)
    v = read_volume(tmp_path / "v.npy", spacing=(1, 2, 3))
    assert v.shape == (5, 6, 7)
    np.testing.assert_allclose(v.data, vol)
    np.testing.assert_allclose(v.spacing, [1, 2, 3])
    np.testing.assert_allclose(v.to_world([[1, 1, 1]]), [[1, 2, 3]])


def test_npz_keys(tmp_path, vol):
    np.savez(tmp_path / "one.npz", anything=vol)
    np.testing.assert_allclose(read_volume(tmp_path / "one.npz").data, vol)
    np.savez(tmp_path / "two.npz", a=vol, b=vol * 2)
    np.testing.assert_allclose(read_volume(tmp_path / "two.npz", key="b").data, vol * 2)
    with pytest.raises(FileFormatError, match="name one with key"):
        read_volume(tmp_path / "two.npz")
    with pytest.raises(FileFormatError, match="no array 'c'"):
        read_volume(tmp_path / "two.npz", key="c")


def test_nifti_affine_is_honoured(tmp_path, vol):
    import nibabel

    aff = np.array([[-2.0, 0, 0, 10], [0, 3, 0, -5], [0, 0, 1.5, 2], [0, 0, 0, 1]])
    nibabel.save(nibabel.Nifti1Image(vol, aff), tmp_path / "v.nii.gz")
    v = read_volume(tmp_path / "v.nii.gz")
    np.testing.assert_allclose(v.affine, aff)
    np.testing.assert_allclose(v.data, vol)
    np.testing.assert_allclose(v.spacing, [2, 3, 1.5])
    np.testing.assert_allclose(v.to_world([[1, 2, 3]]), [[8, 1, 6.5]])
    # a gradient along +i in voxels points along -x in the world (flipped axis)
    np.testing.assert_allclose(v.normals_to_world([[1.0, 0, 0]]), [[-1, 0, 0]])
    # spacing overrides the zooms but keeps the orientation
    v2 = read_volume(tmp_path / "v.nii.gz", spacing=1.0)
    np.testing.assert_allclose(v2.affine[:3, :3], np.diag([-1.0, 1, 1]))


def test_bundled_anatomical_reads():
    import os

    import nibabel

    p = os.path.join(os.path.dirname(nibabel.__file__), "tests", "data", "anatomical.nii")
    v = read_volume(p)
    assert v.shape == (33, 41, 25)
    np.testing.assert_allclose(v.spacing, [2, 2, 2])


def test_freesurfer_and_minc_volumes_read_with_their_affines(tmp_path, vol):
    import os

    import nibabel

    aff = np.array([[0, 0, 1.5, -3], [-2.0, 0, 0, 10], [0, 3, 0, -5], [0, 0, 0, 1]])
    for name in ("v.mgz", "v.mgh"):
        nibabel.save(nibabel.MGHImage(vol, aff), tmp_path / name)
        v = read_volume(tmp_path / name)
        np.testing.assert_allclose(v.data, vol)
        np.testing.assert_allclose(v.affine, aff, atol=1e-5)
        np.testing.assert_allclose(v.spacing, [2, 3, 1.5], rtol=1e-6)
    data = os.path.join(os.path.dirname(nibabel.__file__), "tests", "data")
    m = read_volume(os.path.join(data, "minc1_1_scale.mnc"))      # MINC 1 (netCDF)
    ref = nibabel.load(os.path.join(data, "minc1_1_scale.mnc"))
    assert m.shape == ref.shape == (10, 20, 20)
    np.testing.assert_allclose(m.affine, ref.affine)
    with pytest.raises(FileFormatError, match="4-D MINC series"):
        read_volume(os.path.join(data, "minc1_4d.mnc"))
    # a 4-D MGH series: one frame at a time, as a NIfTI series
    series = np.stack([vol, 2 * vol], axis=3)
    nibabel.save(nibabel.MGHImage(series, aff), tmp_path / "s.mgz")
    np.testing.assert_allclose(read_volume(tmp_path / "s.mgz", frame=1).data, 2 * vol)
    (tmp_path / "bad.mgz").write_bytes(b"not a volume")
    with pytest.raises(FileFormatError, match="not a readable gzipped FreeSurfer MGH"):
        read_volume(tmp_path / "bad.mgz")


def test_tiff_stack_and_folder(tmp_path, vol):
    import tifffile

    zyx = np.transpose(vol, (2, 1, 0))
    tifffile.imwrite(tmp_path / "s.tif", zyx)
    v = read_volume(tmp_path / "s.tif")
    np.testing.assert_allclose(v.data, vol)      # back to (x, y, z)
    folder = tmp_path / "slices"
    folder.mkdir()
    for k in range(zyx.shape[0]):
        tifffile.imwrite(folder / f"z{k:03d}.tif", zyx[k])
    np.testing.assert_allclose(read_volume(folder).data, vol)


def test_raw(tmp_path):
    a = np.arange(24, dtype=">u2").reshape(2, 3, 4)
    (tmp_path / "v.raw").write_bytes(b"HDR!" + a.tobytes())
    v = read_volume(tmp_path / "v.raw", shape=(2, 3, 4), dtype="uint16", byte_order=">",
                    offset=4)
    np.testing.assert_array_equal(v.data, a)
    with pytest.raises(ValidationError, match="needs shape"):
        read_volume(tmp_path / "v.raw")
    with pytest.raises(FileFormatError, match="bytes"):
        read_volume(tmp_path / "v.raw", shape=(2, 3, 5), dtype="uint16")


def test_missing_and_unknown_and_corrupt(tmp_path):
    with pytest.raises(FileFormatError, match="no such file"):
        read_volume(tmp_path / "nope.nii")
    (tmp_path / "v.xyzw").write_text("hello")
    with pytest.raises(FileFormatError, match="unknown volume format"):
        read_volume(tmp_path / "v.xyzw")
    (tmp_path / "bad.nii").write_bytes(b"\x00garbage" * 10)
    with pytest.raises(FileFormatError, match="NIfTI"):
        read_volume(tmp_path / "bad.nii")
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    with pytest.raises(FileFormatError, match="npy"):
        read_volume(tmp_path / "bad.npy")
    (tmp_path / "bad.tif").write_bytes(b"II*\x00junk")
    with pytest.raises(FileFormatError, match="TIFF"):
        read_volume(tmp_path / "bad.tif")


def test_bad_arrays(tmp_path):
    with pytest.raises(ValidationError, match="3-D"):
        check_volume_array(np.zeros((4, 4)))
    np.save(tmp_path / "flat.npy", np.zeros((4, 4)))
    with pytest.raises(SurfelsError, match="3-D"):
        read_volume(tmp_path / "flat.npy")
    with pytest.raises(ValidationError, match="at least 2"):
        check_volume_array(np.zeros((1, 4, 4)))
    with pytest.raises(ValidationError, match="real numbers"):
        check_volume_array(np.zeros((3, 3, 3), dtype=complex))
    a = np.ones((3, 3, 3))
    a[1, 2, 0] = np.nan
    with pytest.raises(ValidationError, match=r"NaN at index \(1, 2, 0\)"):
        check_volume_array(a)
    assert check_volume_array(a, fill_nan=0.0)[1, 2, 0] == 0.0
    assert check_volume_array(np.zeros((3, 3, 3, 1))).shape == (3, 3, 3)
    with pytest.raises(ValidationError, match="singular"):
        Volume(np.zeros((3, 3, 3)), np.zeros((4, 4)))
    with pytest.raises(ValidationError, match="spacing"):
        spacing_affine((1, -1, 1))
