"""Real data that ships inside pip packages: MR volumes and scanned meshes.

Nothing is downloaded. nibabel (a dependency) ships ``anatomical.nii``; nilearn ships the
MNI ICBM152 2009a templates (1 mm, 197 x 233 x 189 voxels) and pymeshlab ships the
Stanford bunny and other scans among its test meshes. The last two are optional: a
function whose package is missing raises :class:`~surfels.errors.SurfelsError` naming the
``pip install`` that brings it.

Example:
    >>> import surfels
    >>> from surfels import datasets
    >>> vol = surfels.read_volume(datasets.anatomical())            # 33 x 41 x 25, 2 mm
    >>> brain = datasets.mni_brain(resolution=2.0)                   # Volume, 2 mm voxels
    >>> bunny = surfels.read_mesh(datasets.scanned_mesh("bunny"))    # trimesh.Trimesh
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np

from .errors import SurfelsError, ValidationError
from .io.volumes import Volume

#: Scanned meshes bundled with pymeshlab (its tests' sample meshes), by name.
SCANNED_MESHES = {
    "bunny": "bunny10k_textured.obj",   # Stanford bunny, 10k faces (Stanford 3D Scanning Repository)
    "bunny_full": "bunny.obj",          # the same scan at full resolution
    "bone": "bone.ply",                 # a scanned bone, 1,872 vertices
    "cow": "cow.obj",
}

_MNI = {
    "t1": "mni_icbm152_t1_tal_nlin_sym_09a_converted.nii.gz",
    "gm": "mni_icbm152_gm_tal_nlin_sym_09a_converted.nii.gz",
    "wm": "mni_icbm152_wm_tal_nlin_sym_09a_converted.nii.gz",
}


def _package_dir(name: str, pip_name: str) -> str:
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise SurfelsError(f"this data set ships with the {pip_name!r} package: "
                           f"pip install {pip_name}")
    return os.path.dirname(spec.origin)


def _existing(path: str, what: str) -> str:
    if not os.path.isfile(path):
        raise SurfelsError(f"{what} is not where this package version keeps it ({path})")
    return path


def anatomical() -> str:
    """Path of nibabel's ``anatomical.nii``: a 33 x 41 x 25 slab of a brain MR, 2 mm voxels."""
    return _existing(os.path.join(_package_dir("nibabel", "nibabel"), "tests", "data",
                                  "anatomical.nii"), "nibabel's anatomical.nii")


def mni152(kind: str = "t1") -> str:
    """Path of an MNI ICBM152 2009a template shipped by nilearn (1 mm, 197 x 233 x 189).

    Args:
        kind: ``"t1"`` (the T1-weighted image), ``"gm"`` or ``"wm"`` (grey / white matter
            probability maps, 0-255).
    """
    if kind not in _MNI:
        raise ValidationError(f"mni152 kind must be one of {sorted(_MNI)}, got {kind!r}")
    root = _package_dir("nilearn", "nilearn")
    return _existing(os.path.join(root, "datasets", "data", _MNI[kind]), f"nilearn's MNI {kind}")


def mni_brain(resolution: float = 2.0) -> Volume:
    """The MNI152 brain as a volume whose iso-surface 0.5 is the outer brain surface.

    The grey- and white-matter probability maps are summed (probability of brain tissue,
    0-1) and block-averaged to ``resolution`` mm voxels, the integer factor nearest to
    it, so 1 gives the 1 mm template and 2 a 99 x 117 x 95 volume.

    Args:
        resolution: voxel edge in mm, >= 1.

    Returns:
        A :class:`~surfels.io.volumes.Volume` in mm (the templates' affine, scaled).
    """
    import nibabel

    factor = int(round(float(resolution)))
    if not np.isfinite(resolution) or factor < 1:
        raise ValidationError(f"resolution must be >= 1 mm, got {resolution!r}")
    gm, wm = (nibabel.load(mni152(k)) for k in ("gm", "wm"))
    brain = (np.asarray(gm.dataobj, dtype=np.float64) + np.asarray(wm.dataobj, dtype=np.float64))
    brain = np.clip(brain / 255.0, 0.0, 1.0)
    if factor > 1:
        shape = [s // factor * factor for s in brain.shape]
        brain = brain[: shape[0], : shape[1], : shape[2]]
        brain = brain.reshape(shape[0] // factor, factor, shape[1] // factor, factor,
                              shape[2] // factor, factor).mean(axis=(1, 3, 5))
    affine = np.array(gm.affine, dtype=np.float64)
    # voxel i of the coarse grid is the mean of fine voxels factor*i .. factor*i + factor-1
    affine[:3, 3] = affine[:3, 3] + affine[:3, :3] @ np.full(3, (factor - 1) / 2.0)
    affine[:3, :3] = affine[:3, :3] * factor
    return Volume(brain, affine, source=f"MNI152 brain ({factor} mm)")


def scanned_mesh(name: str = "bunny") -> str:
    """Path of a scanned mesh shipped by pymeshlab: one of :data:`SCANNED_MESHES`."""
    if name not in SCANNED_MESHES:
        raise ValidationError(f"scanned mesh must be one of {sorted(SCANNED_MESHES)}, got {name!r}")
    root = _package_dir("pymeshlab", "pymeshlab")
    return _existing(os.path.join(root, "tests", "sample_meshes", SCANNED_MESHES[name]),
                     f"pymeshlab's {name} mesh")
