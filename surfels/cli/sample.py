"""``surfels sample``: a volume, mesh or point set -> a PLY particle file (thesis §7)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from .main import app
from .progress import stage_bars


def _numbers(kind, what: str, example: str, count=None):
    """A typer callback parsing 'a,b,c' (or 'axbxc') into a tuple of ``kind``."""
    def parse(text: Optional[str]):
        if text is None:
            return None
        try:
            values = tuple(kind(x) for x in text.replace("x", ",").split(","))
        except ValueError:
            values = ()
        if not values or (count is not None and len(values) not in count):
            raise typer.BadParameter(f"{what} must look like {example}, got {text!r}")
        return values
    return parse


@app.command(short_help="Sample a volume, mesh or point set into a particle file.")
def sample(
    input: Path = typer.Argument(..., metavar="INPUT",
                                 help="volume (.nii .nii.gz .npy .npz .tif .raw), mesh "
                                      "(.obj .ply .stl .off) or point set (.xyz .ply)"),
    output: Path = typer.Argument(..., metavar="OUTPUT", help="particle file to write (.ply)"),
    size: Optional[float] = typer.Option(None, "--size", "-s", show_default="1; estimated for "
                                         "point sets", help="particle size: voxels for volumes, "
                                         "file units for meshes"),
    hetero: Optional[float] = typer.Option(None, "--hetero", help="make a heterogeneous system "
                                           "with this normal std-dev threshold (thesis 7.1: "
                                           "0.1-0.25)"),
    iterations: int = typer.Option(10, "--iterations", "-k", min=0, help="settling iterations"),
    iso: Optional[float] = typer.Option(None, "--iso", show_default="Otsu's threshold",
                                        help="iso level of a volume"),
    shape: Optional[str] = typer.Option(None, help="raw volumes: I,J,K",
                                        callback=_numbers(int, "--shape", "64,64,64", (3,))),
    dtype: Optional[str] = typer.Option(None, help="raw volumes: dtype, e.g. uint8"),
    spacing: Optional[str] = typer.Option(None, help="voxel spacing, one or three numbers",
                                          callback=_numbers(float, "--spacing", "0.5 or "
                                                            "0.5,0.5,1", (1, 3))),
    fill_nan: Optional[float] = typer.Option(None, "--fill-nan", help="volumes: replace NaN "
                                             "voxels by this value"),
    colormap: Optional[str] = typer.Option(None, "--colormap", help="volumes: color the "
                                           "particles by intensity through this colormap "
                                           "(gray, viridis, hot, bone, coolwarm, labels)"),
    color_volume: Optional[Path] = typer.Option(None, "--color-volume", help="volumes: read "
                                                "the colors from this volume beside INPUT (same "
                                                "world frame): intensities (--colormap), labels "
                                                "(--labels) or RGB (.npy of shape I,J,K,3)"),
    labels: bool = typer.Option(False, "--labels", help="the color volume (or INPUT) holds "
                                "labels: each label gets its own color"),
    largest: bool = typer.Option(False, "--largest", help="volumes: sample only the largest "
                                 "object, its inner pockets filled and its cut at the volume's "
                                 "border closed (one closed surface, no specks)"),
    frame: Optional[int] = typer.Option(None, "--frame", min=0, help="volumes: the 3-D volume "
                                        "to sample out of a 4-D series (fMRI, diffusion)"),
    inside: str = typer.Option("auto", "--inside", help="volumes: which side of the level "
                               "is the object: high, low, or auto (the side the volume's "
                               "border mostly is not; 'surfels info' says which it takes)"),
    ascii: bool = typer.Option(False, "--ascii", help="write an ASCII PLY"),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="no progress bars"),
) -> None:
    """Sample INPUT into oriented particles and write them to OUTPUT (a PLY file).

    The file is in the input's units (world units: the volume's spacing or affine, the
    mesh's coordinates), so it lines up with INPUT and with the mesh 'surfels mesh'
    makes of it; its header keeps the scale (one model unit, the smallest particle
    size) for reading it back. OUTPUT must end in .ply: a mesh is made from the particle
    file by 'surfels mesh'. OUTPUT is written only when sampling produced particles (an
    existing file is left alone otherwise).
    """
    from ..errors import SurfelsError
    from ..io import save
    from ..io.paths import not_the_input
    from ..sampling import input_kind, sample_file

    if output.suffix.lower() != ".ply":
        raise typer.BadParameter(f"OUTPUT must be a .ply particle file, got {output.name!r} "
                                 "(to make a mesh: surfels sample IN OUT.ply, then surfels mesh "
                                 "OUT.ply MESH.obj)")
    not_the_input(output, input)
    kind = input_kind(input)
    kw = {}
    if kind == "volume":
        kw = {"shape": shape, "dtype": dtype, "fill_nan": fill_nan,
              "spacing": list(spacing) if spacing is not None else None}
        kw = {k: v for k, v in kw.items() if v is not None}
        if largest:
            kw["largest"] = True
        if frame is not None:
            kw["frame"] = frame
        if inside not in ("auto", "high", "low"):
            raise typer.BadParameter(f"--inside must be auto, high or low, got {inside!r}")
        if inside != "auto":
            kw["inside"] = inside
    elif (shape or dtype or spacing or fill_nan is not None or largest or inside != "auto"
          or frame is not None):
        raise typer.BadParameter("--shape, --dtype, --spacing, --fill-nan, --largest, --inside "
                                 "and --frame apply to volumes only")
    if kind != "volume" and (colormap or color_volume or labels):
        raise typer.BadParameter("--colormap, --color-volume and --labels apply to volumes only "
                                 "(a mesh brings its own colors)")
    if colormap is not None:
        from ..render.colors import COLORMAP_NAMES

        if colormap.lower() not in COLORMAP_NAMES:
            raise typer.BadParameter(f"unknown --colormap {colormap!r}; known: "
                                     f"{', '.join(COLORMAP_NAMES)}")
    kw.update({k: v for k, v in (("colormap", colormap), ("color_volume", color_volume))
               if v is not None})
    if labels:
        kw["labels"] = True
    with stage_bars(quiet, transient=False) as update:
        system = sample_file(input, size=size, hetero=hetero, iterations=iterations, iso=iso,
                             progress=lambda stage, done, total: update(stage, stage, done, total),
                             **kw)
    if system.n == 0:
        raise SurfelsError(f"{input}: sampling produced no particles (is the iso level inside "
                           f"the data's range, the size not too large?); {output} was not written")
    save(system, output, ascii=ascii)
    world = system.sizes * system.scale
    looks = "" if system.colors is None else ", with colors"
    print(f"wrote {output}: {system.n} particles ({kind}{looks}), sizes {world.min():g}.."
          f"{world.max():g} in the input's units, scale {system.scale:g}")
