"""Volume readers: NIfTI, FreeSurfer MGH/MGZ, MINC, .npy/.npz, TIFF stacks and raw files
(thesis §7.0).

Every reader returns a :class:`Volume`: a 3-D float64 array indexed (i, j, k) and the
4x4 affine that maps voxel indices to world coordinates (millimetres for the MR formats,
which nibabel reads, the given voxel spacing otherwise). Sampling works in world
coordinates, so voxel spacing and orientation are honoured.

Axis order: the MR formats and NumPy arrays are used as stored. A TIFF stack is stored as
(pages, rows, columns) = (z, y, x); it is transposed so that i = column (x), j = row
(y), k = page (z).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FileFormatError, ValidationError
from .formats import FORMATS, suffix_of, suffixes
from .paths import regular_file

VOLUME_SUFFIXES = suffixes(reads="volume")
"""File name endings read_volume understands (a folder of TIFF slices also works)."""
MR_SUFFIXES = {f.suffix: f.description for f in FORMATS if f.reader == "nibabel"}
"""The volume formats nibabel reads, with their affines: ending -> description."""


@dataclass
class Volume:
    """A scalar volume on a regular grid.

    Attributes:
        data: (I, J, K) float64 voxel values, all finite.
        affine: (4, 4) voxel index -> world coordinates (homogeneous).
        source: where it came from (a path or "<array>").
    """

    data: np.ndarray
    affine: np.ndarray
    source: str = "<array>"

    def __post_init__(self):
        self.data = check_volume_array(self.data, self.source)
        aff = np.asarray(self.affine, dtype=np.float64)
        if aff.shape != (4, 4) or not np.all(np.isfinite(aff)):
            raise ValidationError(f"{self.source}: affine must be a finite 4x4 matrix, got "
                                  f"shape {aff.shape}")
        if abs(np.linalg.det(aff[:3, :3])) < 1e-12:
            raise ValidationError(f"{self.source}: affine is singular (a voxel has zero volume)")
        self.affine = aff

    @property
    def shape(self) -> tuple[int, int, int]:
        """(I, J, K) voxel counts."""
        return tuple(int(x) for x in self.data.shape)

    @property
    def spacing(self) -> np.ndarray:
        """(3,) world length of one voxel step along i, j, k."""
        return np.linalg.norm(self.affine[:3, :3], axis=0)

    def to_world(self, ijk: np.ndarray) -> np.ndarray:
        """Map (N, 3) voxel coordinates to (N, 3) world coordinates."""
        return np.asarray(ijk, dtype=np.float64) @ self.affine[:3, :3].T + self.affine[:3, 3]

    def normals_to_world(self, g: np.ndarray) -> np.ndarray:
        """Map (N, 3) gradient directions in voxel coordinates to unit world normals.

        A gradient transforms with the inverse transpose of the linear part.
        """
        w = np.asarray(g, dtype=np.float64) @ np.linalg.inv(self.affine[:3, :3])
        return w / np.maximum(np.linalg.norm(w, axis=1, keepdims=True), 1e-300)


def spacing_affine(spacing=None) -> np.ndarray:
    """A diagonal affine for a voxel spacing (scalar or 3 numbers; default 1)."""
    if spacing is None:
        sp = np.ones(3)
    else:
        sp = np.broadcast_to(np.asarray(spacing, dtype=np.float64).reshape(-1), (3,)).copy() \
            if np.size(spacing) in (1, 3) else None
        if sp is None:
            raise ValidationError(f"voxel spacing must be one or three numbers, got {spacing!r}")
    if not np.all(np.isfinite(sp)) or np.any(sp <= 0):
        raise ValidationError(f"voxel spacing must be finite and > 0, got {sp.tolist()}")
    aff = np.eye(4)
    aff[[0, 1, 2], [0, 1, 2]] = sp
    return aff


def check_volume_array(data, source: str = "<array>", fill_nan: float | None = None) -> np.ndarray:
    """Validate a volume array: 3-D (trailing singleton axes dropped), numeric, finite.

    Args:
        data: array-like.
        source: name used in error messages.
        fill_nan: replace NaN voxels with this value instead of failing.

    Returns:
        (I, J, K) float64 C-contiguous array.

    Raises:
        ValidationError: wrong dimensionality, too small, non-numeric or non-finite values.
    """
    try:
        arr = np.asarray(data)
    except Exception as exc:  # noqa: BLE001 - anything array-like may fail its own way
        raise ValidationError(f"{source}: not an array ({exc})") from exc
    if arr.dtype.kind not in "biuf":
        raise ValidationError(f"{source}: volume must hold real numbers, got dtype {arr.dtype}")
    while arr.ndim > 3 and arr.shape[-1] == 1:
        arr = arr[..., 0]
    if arr.ndim != 3:
        hint = ""
        if arr.ndim == 2:
            hint = " (a single image? stack slices into a 3-D array)"
        elif arr.ndim == 4:
            hint = (f" (a series of {arr.shape[3]} 3-D volumes: pick one with frame=N, CLI "
                    f"--frame N, 0 <= N < {arr.shape[3]})")
        err = ValidationError(f"{source}: a volume must be 3-D, got a {arr.ndim}-D array of "
                              f"shape {arr.shape}{hint}")
        err.series = int(arr.shape[3]) if arr.ndim == 4 else None   # (for surfels info)
        raise err
    if min(arr.shape) < 2:
        raise ValidationError(f"{source}: every axis needs at least 2 voxels, got shape "
                              f"{arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if fill_nan is not None:
        if not np.isfinite(fill_nan):
            raise ValidationError(f"fill_nan must be finite, got {fill_nan}")
        arr = np.where(np.isnan(arr), float(fill_nan), arr)
    bad = ~np.isfinite(arr)
    if bad.any():
        first = tuple(int(x) for x in np.argwhere(bad)[0])
        kind = "NaN" if np.isnan(arr[first]) else "infinite"
        raise ValidationError(f"{source}: volume holds {int(bad.sum())} non-finite voxel(s) "
                              f"(first: {kind} at index {first}); clean the data or pass "
                              f"fill_nan=<value> (CLI: --fill-nan)")
    return arr


def read_volume(path, *, shape=None, dtype=None, spacing=None, key: str | None = None,
                byte_order: str = "<", offset: int = 0, fill_nan: float | None = None,
                frame: int | None = None) -> Volume:
    """Read a scalar volume.

    Args:
        path: a ``.nii``/``.nii.gz`` (NIfTI), ``.mgh``/``.mgz`` (FreeSurfer) or ``.mnc``
            (MINC 1; MINC 2 with the h5py package) volume, whose affine is used, ``.npy``,
            ``.npz`` (the array named ``key``, else the only one, else
            ``volume``/``data``), ``.tif``/``.tiff`` (a multi-page stack), a folder of
            TIFF slices (sorted by name), or a ``.raw``/``.bin`` file (needs ``shape`` and
            ``dtype``).
        shape: (I, J, K) of a raw file (C order).
        dtype: NumPy dtype of a raw file (e.g. ``"uint8"``, ``"int16"``).
        spacing: voxel spacing (scalar or 3 numbers) for formats without one; for the MR
            formats it replaces the header's zooms while keeping the orientation.
        key: array name inside an ``.npz``.
        byte_order: ``"<"`` little or ``">"`` big endian, raw files only.
        offset: bytes to skip at the start of a raw file (a header).
        fill_nan: replace NaN voxels by this value instead of raising.
        frame: the one 3-D volume to read out of a 4-D series (an fMRI or diffusion scan:
            ``data[..., frame]``).

    Returns:
        The Volume.

    Raises:
        FileFormatError: missing file, unknown or unreadable format.
        ValidationError: the data is not a finite 3-D volume, or bad arguments.
    """
    path = Path(path)
    src = str(path)
    if not path.exists():
        raise FileFormatError(f"{src}: no such file")
    if path.is_dir():
        data = _read_tiff_folder(path)
        return Volume(check_volume_array(_frame_of(data, frame, src), src, fill_nan),
                      spacing_affine(spacing), src)
    regular_file(path, "volume file")
    suf = suffix_of(path)
    if suf in MR_SUFFIXES:
        data, affine = _read_mr(path, suf)
        if spacing is not None:
            sp = np.diag(spacing_affine(spacing))[:3]
            affine = affine.copy()
            affine[:3, :3] = affine[:3, :3] / np.linalg.norm(affine[:3, :3], axis=0) * sp
        return Volume(check_volume_array(_frame_of(data, frame, src), src, fill_nan), affine, src)
    if suf == ".npy":
        _check_npy_size(path)
        data = _guard(src, "NumPy .npy", lambda: np.load(path, allow_pickle=False))
    elif suf == ".npz":
        data = _read_npz(path, key)
    elif suf in (".tif", ".tiff"):
        data = _read_tiff(path)
    elif suf in (".raw", ".bin"):
        data = _read_raw(path, shape, dtype, byte_order, offset)
    else:
        raise FileFormatError(f"{src}: unknown volume format '{suf or path.name}'; "
                              f"expected one of {', '.join(VOLUME_SUFFIXES)} or a folder of "
                              f"TIFF slices")
    return Volume(check_volume_array(_frame_of(data, frame, src), src, fill_nan),
                  spacing_affine(spacing), src)


def _frame_of(data, frame: int | None, src: str):
    """``data[..., frame]`` of a 4-D series (``frame`` None: ``data`` as it is)."""
    if frame is None:
        return data
    arr = np.asarray(data)
    if isinstance(frame, bool) or int(frame) != frame:
        raise ValidationError(f"frame must be a whole number, got {frame!r}")
    if arr.ndim != 4:
        raise ValidationError(f"{src}: frame={frame} picks a volume out of a 4-D series; this "
                              f"file holds a {arr.ndim}-D array of shape {arr.shape}")
    if not 0 <= frame < arr.shape[3]:
        raise ValidationError(f"{src}: frame {frame} is out of range: the series holds "
                              f"{arr.shape[3]} volumes (0 .. {arr.shape[3] - 1})")
    return arr[..., int(frame)]


def _guard(src: str, what: str, fn):
    try:
        return fn()
    except FileFormatError:
        raise
    except Exception as exc:  # noqa: BLE001 - readers raise many exception types
        raise FileFormatError(f"{src}: not a readable {what} file ({type(exc).__name__}: "
                              f"{exc})") from exc


MAX_VOXELS = 2 ** 30
"""Most voxels a volume may declare (8 GiB as float64): a header may claim any shape."""


def _check_voxels(path, shape) -> None:
    count = math.prod(int(s) for s in shape)
    if count > MAX_VOXELS:
        raise FileFormatError(f"{path}: declares shape {tuple(int(s) for s in shape)}, "
                              f"{count:,} voxels, more than the {MAX_VOXELS:,} surfels reads")


def _check_npy_size(path: Path) -> None:
    """Compare a .npy header's shape with the bytes that follow it."""
    try:
        with open(path, "rb") as fh:
            fmt = np.lib.format
            version = fmt.read_magic(fh)
            read = fmt.read_array_header_1_0 if version == (1, 0) else fmt.read_array_header_2_0
            shape, _, dtype = read(fh)
            body = fh.tell()
    except Exception:  # noqa: BLE001 - np.load reports a malformed header in its words
        return
    _check_voxels(path, shape)
    need = math.prod(shape) * dtype.itemsize
    have = path.stat().st_size - body
    if dtype.hasobject or have < need:
        raise FileFormatError(f"{path}: not a readable NumPy .npy file (its header declares "
                              f"shape {tuple(shape)} of {dtype}, {need:,} bytes; {have:,} follow)")


def _read_mr(path: Path, suf: str):
    import nibabel

    what = MR_SUFFIXES[suf]

    def load():
        try:
            img = nibabel.load(str(path))
        except ModuleNotFoundError as exc:   # MINC 2 is HDF5
            raise FileFormatError(f"{path}: reading this {what} needs the {exc.name} "
                                  f"package (pip install {exc.name})") from exc
        _check_voxels(path, img.shape)
        if suf == ".mnc" and len(img.shape) > 3:
            raise FileFormatError(f"{path}: a {len(img.shape)}-D MINC series of shape "
                                  f"{tuple(img.shape)}; surfels reads 3-D MINC volumes (save "
                                  "the frame you want as NIfTI, whose series frame=N reads)")
        return np.asanyarray(img.dataobj), np.asarray(img.affine, dtype=np.float64)

    return _guard(str(path), what, load)


def _read_npz(path: Path, key):
    def load():
        with np.load(path, allow_pickle=False) as z:
            names = list(z.files)
            if key is not None:
                if key not in names:
                    raise FileFormatError(f"{path}: no array '{key}' in the .npz (it holds "
                                          f"{', '.join(names) or 'nothing'})")
                return z[key]
            if len(names) == 1:
                return z[names[0]]
            for k in ("volume", "data"):
                if k in names:
                    return z[k]
            raise FileFormatError(f"{path}: the .npz holds {len(names)} arrays "
                                  f"({', '.join(names) or 'none'}); name one with key=")

    return _guard(str(path), "NumPy .npz", load)


def _tiff_to_xyz(arr: np.ndarray) -> np.ndarray:
    if arr.ndim == 3:
        return np.transpose(arr, (2, 1, 0))
    return arr  # wrong dimensionality is reported by check_volume_array


def _read_tiff(path: Path):
    import tifffile

    arr = _guard(str(path), "TIFF", lambda: tifffile.imread(str(path)))
    if arr.size == 0:
        raise FileFormatError(f"{path}: not a readable TIFF file (no image data)")
    return _tiff_to_xyz(arr)


def _read_tiff_folder(path: Path):
    import tifffile

    files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".tif", ".tiff"))
    if not files:
        raise FileFormatError(f"{path}: folder holds no .tif/.tiff slices")
    slices = [_guard(str(f), "TIFF", lambda f=f: tifffile.imread(str(f))) for f in files]
    shapes = {s.shape for s in slices}
    if len(shapes) != 1 or slices[0].ndim != 2:
        raise FileFormatError(f"{path}: slices must be 2-D images of one shape, got "
                              f"{sorted(shapes)}")
    return _tiff_to_xyz(np.stack(slices))


def _read_raw(path: Path, shape, dtype, byte_order, offset):
    if shape is None or dtype is None:
        raise ValidationError(f"{path}: a raw volume needs shape=(I, J, K) and dtype=")
    try:
        shp = tuple(int(s) for s in shape)
    except (TypeError, ValueError) as exc:
        raise ValidationError(f"raw shape must be three integers, got {shape!r}") from exc
    if len(shp) != 3 or min(shp) < 1:
        raise ValidationError(f"raw shape must be three positive integers, got {shape!r}")
    if byte_order not in ("<", ">"):
        raise ValidationError(f"byte_order must be '<' or '>', got {byte_order!r}")
    try:
        dt = np.dtype(dtype).newbyteorder(byte_order)
    except TypeError as exc:
        raise ValidationError(f"unknown raw dtype {dtype!r}") from exc
    if int(offset) < 0:
        raise ValidationError(f"raw offset must be >= 0, got {offset}")
    need = math.prod(shp) * dt.itemsize + int(offset)  # Python ints: no overflow
    have = path.stat().st_size
    if have != need:
        raise FileFormatError(f"{path}: raw file has {have} bytes, shape {shp} of {dt.name} "
                              f"with offset {offset} needs {need}")
    data = np.fromfile(path, dtype=dt, offset=int(offset))
    return data.reshape(shp)
