"""The one table of file suffixes (README "File formats"): what each file ending holds, and
what surfels reads from it or writes into it.

Every reader, writer and message that names file endings takes them from ``FORMATS``
through ``suffixes``: the sampler and ``surfels info`` (what a file holds), LOAD and
SAVE of the script language, the mesh writer, the renderer's inputs and outputs. A new
format is one row here plus its reader or writer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

KINDS = ("particles", "mesh", "points", "volume", "image", "animation")
"""What a file can hold: a particle system (surfels' PLY), a triangle mesh, an oriented
point set, a scalar volume, a rendered picture, a rendered animation."""


@dataclass(frozen=True)
class FileFormat:
    """One file ending.

    Attributes:
        suffix: the lower-case ending with its dot (``".nii.gz"`` is one ending).
        description: what it is, for messages and the README.
        reads: the kinds surfels reads from it (``KINDS``).
        writes: the kinds surfels writes into it.
        reader: the library that reads it, where another one does (``"nibabel"``: the MR
            volumes, whose headers carry the affine).
    """

    suffix: str
    description: str
    reads: tuple[str, ...] = ()
    writes: tuple[str, ...] = ()
    reader: str = ""


FORMATS: tuple[FileFormat, ...] = (
    FileFormat(".obj", "Wavefront OBJ mesh", ("mesh",), ("mesh",)),
    FileFormat(".ply", "PLY: particles (surfels' own properties), a mesh (with faces) or "
               "points", ("particles", "mesh", "points"), ("particles", "mesh")),
    FileFormat(".stl", "STL mesh", ("mesh",), ("mesh",)),
    FileFormat(".off", "OFF mesh", ("mesh",), ("mesh",)),
    FileFormat(".glb", "binary glTF mesh", ("mesh",)),
    FileFormat(".gltf", "glTF mesh", ("mesh",)),
    FileFormat(".xyz", "text points: x y z [nx ny nz] a row", ("points",)),
    FileFormat(".pts", "text points: x y z [nx ny nz] a row", ("points",)),
    FileFormat(".txt", "text points: x y z [nx ny nz] a row", ("points",)),
    FileFormat(".nii", "NIfTI volume", ("volume",), reader="nibabel"),
    FileFormat(".nii.gz", "gzipped NIfTI volume", ("volume",), reader="nibabel"),
    FileFormat(".mgh", "FreeSurfer MGH volume", ("volume",), reader="nibabel"),
    FileFormat(".mgz", "gzipped FreeSurfer MGH volume", ("volume",), reader="nibabel"),
    FileFormat(".mnc", "MINC volume", ("volume",), reader="nibabel"),
    FileFormat(".npy", "NumPy 3D array", ("volume",)),
    FileFormat(".npz", "NumPy archive holding a 3D array", ("volume",)),
    FileFormat(".tif", "TIFF stack", ("volume",)),
    FileFormat(".tiff", "TIFF stack", ("volume",)),
    FileFormat(".raw", "raw voxels (shape and dtype given)", ("volume",)),
    FileFormat(".bin", "raw voxels (shape and dtype given)", ("volume",)),
    FileFormat(".png", "PNG picture", (), ("image",)),
    FileFormat(".gif", "GIF animation", (), ("animation",)),
    FileFormat(".mp4", "MP4 video (H.264)", (), ("animation",)),
)
"""Every file ending surfels knows, in the order messages list them."""
BY_SUFFIX: dict[str, FileFormat] = {f.suffix: f for f in FORMATS}


def suffixes(reads: str | None = None, writes: str | None = None,
             but: tuple[str, ...] = ()) -> tuple[str, ...]:
    """The endings (``FORMATS`` order) surfels reads a kind from and/or writes it into.

    Args:
        reads: a kind of ``KINDS`` read from the file, or None (any).
        writes: a kind written into the file, or None (any).
        but: endings left out.

    Returns:
        The endings, e.g. ``suffixes(reads="mesh")`` = (".obj", ".ply", ".stl", ...).
    """
    for kind in (reads, writes):
        if kind is not None and kind not in KINDS:
            raise ValueError(f"unknown kind {kind!r}; known: {', '.join(KINDS)}")
    return tuple(f.suffix for f in FORMATS
                 if (reads is None or reads in f.reads) and (writes is None or writes in f.writes)
                 and f.suffix not in but)


def suffix_of(path) -> str:
    """A path's lower-case ending as ``FORMATS`` spells it (``.nii.gz`` whole)."""
    p = Path(path)
    name = p.name.lower()
    for long in (f.suffix for f in FORMATS if f.suffix.count(".") > 1):
        if name.endswith(long):
            return long
    return p.suffix.lower()
