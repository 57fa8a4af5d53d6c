"""Shape specs for the command line: ``sphere:radius=10``, ``torus:major=8,minor=3``,
``plane:nx=10,ny=10``, ``cylinder:radius=5,height=20``, several joined with ``+``
(``sphere:radius=5,center=-6/0/0+sphere:radius=5,center=6/0/0``). Vectors are written
with ``/`` between components. Each spec also knows its analytic surface (for measuring
a morph against it).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import ValidationError
from ..system import ParticleSystem
from .metrics import CylinderSurface, SphereSurface, TorusSurface, UnionSurface

_KINDS = {
    "sphere": {"radius": float, "size": float, "center": "vec"},
    "torus": {"major": float, "minor": float, "size": float, "center": "vec"},
    "plane": {"nx": int, "ny": int, "size": float, "center": "vec"},
    "cylinder": {"radius": float, "height": float, "size": float, "center": "vec",
                 "bump": float},
}
_REQUIRED = {"sphere": ("radius",), "torus": ("major", "minor"), "plane": (), "cylinder": ("radius", "height")}


def _parse_one(text: str) -> tuple[str, dict]:
    kind, _, rest = text.strip().partition(":")
    kind = kind.strip().lower()
    if kind not in _KINDS:
        raise ValidationError(f"unknown shape {kind!r} in {text!r}; use one of {sorted(_KINDS)} "
                              "(e.g. sphere:radius=10) or a .ply file")
    args: dict = {}
    for item in filter(None, (t.strip() for t in rest.split(","))):
        key, eq, val = item.partition("=")
        key = key.strip().lower()
        if not eq or key not in _KINDS[kind]:
            raise ValidationError(f"{kind}: bad argument {item!r}; known: {sorted(_KINDS[kind])}")
        typ = _KINDS[kind][key]
        try:
            if typ == "vec":
                v = [float(x) for x in val.split("/")]
                if len(v) != 3:
                    raise ValueError
                args[key] = tuple(v)
            else:
                args[key] = typ(val)
        except ValueError:
            raise ValidationError(f"{kind}: {key}={val!r} is not a valid "
                                  f"{'x/y/z vector' if typ == 'vec' else typ.__name__}") from None
    missing = [k for k in _REQUIRED[kind] if k not in args]
    if missing:
        raise ValidationError(f"{kind} needs {', '.join(missing)} (e.g. {kind}:"
                              + ",".join(f"{k}=5" for k in _REQUIRED[kind]) + ")")
    _check_ranges(kind, args)
    return kind, args


def _check_ranges(kind: str, args: dict) -> None:
    """Every number of a spec within what the generators and the physics take: a size in
    ``SIZE_RANGE``, lengths and center coordinates finite and within the coordinate
    limit, plane counts from 1 to the particle limit (before any of them is used)."""
    from ..system import COORDINATE_LIMIT, SIZE_RANGE
    from ..volume import MAX_SAMPLED_PARTICLES

    for key, value in args.items():
        name = f"{key} component" if isinstance(value, tuple) else key
        for v in (value if isinstance(value, tuple) else (value,)):
            if key == "size":
                lo, hi = SIZE_RANGE
                if not lo <= v <= hi:  # NaN fails too
                    raise ValidationError(f"{kind}: size={v:g} is out of range: particle sizes are "
                                          f"finite and within [{lo:g}, {hi:g}]")
            elif key in ("nx", "ny"):
                if not 1 <= v <= MAX_SAMPLED_PARTICLES:
                    raise ValidationError(f"{kind}: {key}={v} is out of range: from 1 to "
                                          f"{MAX_SAMPLED_PARTICLES:,}")
            elif not abs(v) <= COORDINATE_LIMIT:
                raise ValidationError(f"{kind}: {name} {v:g} is out of range: lengths and "
                                      f"coordinates are finite and within +-{COORDINATE_LIMIT:g} "
                                      f"(the coordinate limit)")


def _estimate(kind: str, args: dict) -> float:
    """About how many particles a parsed spec makes (its area over a particle's, at the
    sheet's rest spacing a; a plane's nx x ny)."""
    from ..shapes import rest_spacing

    if kind == "plane":
        return float(args.get("nx", 10)) * float(args.get("ny", 10))
    a = rest_spacing(args.get("size", 1.0))
    tile = np.sqrt(3.0) / 2.0 * a * a
    if kind == "sphere":
        return 4 * np.pi * args["radius"] ** 2 / tile
    if kind == "torus":
        return 4 * np.pi ** 2 * abs(args["major"] * args["minor"]) / tile
    return (abs(args["height"]) / (a * np.sqrt(3) / 2) + 1) * max(3.0, 2 * np.pi * abs(args["radius"]) / a)


def _check_count(specs: list[tuple[str, dict]], text: str) -> None:
    """Refuse a spec whose shapes together would make more than the particle limit."""
    from ..volume import MAX_SAMPLED_PARTICLES

    n = sum(_estimate(kind, args) for kind, args in specs)
    if not n <= MAX_SAMPLED_PARTICLES:
        raise ValidationError(f"{text!r} would make about {n:.3g} particles, more than the limit "
                              f"of {MAX_SAMPLED_PARTICLES:,}; use a larger size= or smaller lengths")


def cylinder(radius: float, height: float, size: float = 1.0, center=(0.0, 0.0, 0.0),
             bump: float = 0.0) -> ParticleSystem:
    """An open cylinder about z (rings at the sheet's rest spacing); ``bump`` > 0 pushes a
    Gaussian bump of that height out of its side at +x (figure 2 of the thesis)."""
    from ..shapes import rest_spacing

    if not (np.isfinite(radius) and radius > 0 and np.isfinite(height) and height > 0):
        raise ValidationError(f"cylinder needs radius, height > 0, got {radius}, {height}")
    a = rest_spacing(size)
    nz = max(2, int(round(height / (a * np.sqrt(3) / 2))) + 1)
    nu = max(3, int(round(2 * np.pi * radius / a)))
    q, k = np.meshgrid(np.arange(nz), np.arange(nu), indexing="ij")
    u = 2 * np.pi * (k + 0.5 * (q % 2)) / nu
    z = (q - (nz - 1) / 2) * a * np.sqrt(3) / 2
    u, z = u.ravel(), z.ravel()
    r = np.full(u.shape, float(radius))
    if bump > 0:
        w = 2.5 * a
        ang = np.angle(np.exp(1j * u))
        r = r + bump * np.exp(-((radius * ang) ** 2 + z ** 2) / (2 * w * w))
    pos = np.stack([r * np.cos(u), r * np.sin(u), z], 1) + np.asarray(center, dtype=float)
    nrm = np.stack([np.cos(u), np.sin(u), np.zeros_like(u)], 1)
    return ParticleSystem(pos, nrm, np.full(len(u), float(size)))


def _build(kind: str, args: dict):
    from .. import shapes

    c = args.get("center", (0.0, 0.0, 0.0))
    if kind == "sphere":
        return shapes.sphere(args["radius"], size=args.get("size", 1.0), center=c), \
            SphereSurface(args["radius"], c)
    if kind == "torus":
        return shapes.torus(args["major"], args["minor"], size=args.get("size", 1.0), center=c), \
            TorusSurface(args["major"], args["minor"], c)
    if kind == "cylinder":
        return cylinder(args["radius"], args["height"], args.get("size", 1.0), c, args.get("bump", 0.0)), \
            CylinderSurface(args["radius"], args["height"], c)
    return shapes.plane(args.get("nx", 10), args.get("ny", 10), size=args.get("size", 1.0), center=c), None


def parse_shape(text: str):
    """Build the system of a spec or PLY path.

    Args:
        text: a shape spec (see the module docstring) or a path to a PLY file.

    Returns:
        (ParticleSystem, analytic surface or None): the surface is None for files and planes.
    """
    if not isinstance(text, str) or not text.strip():
        raise ValidationError("empty shape: give a PLY file or a spec like sphere:radius=10")
    if ":" not in text or Path(text).suffix.lower() == ".ply":
        from ..io import load

        if not Path(text).exists():
            raise ValidationError(f"{text!r} is neither a shape spec (e.g. sphere:radius=10) "
                                  "nor an existing PLY file")
        from ..io.formats import BY_SUFFIX, suffix_of

        fmt = BY_SUFFIX.get(suffix_of(text))
        kind = {"mesh": "a mesh", "points": "a point set", "volume": "a volume"}
        if fmt is not None and fmt.suffix != ".ply" and fmt.reads and fmt.reads[0] in kind:
            raise ValidationError(f"{text}: {kind[fmt.reads[0]]} ({fmt.description}), not a "
                                  f"particle file; sample it into particles first: surfels "
                                  f"sample {text} OUT.ply")
        return load(text), None
    specs = [_parse_one(t) for t in text.split("+")]
    _check_count(specs, text)
    parts = [_build(*spec) for spec in specs]
    system = ParticleSystem.concatenate([p[0] for p in parts])
    surfaces = [p[1] for p in parts]
    if any(s is None for s in surfaces):
        surface = None
    else:
        surface = surfaces[0] if len(surfaces) == 1 else UnionSurface(tuple(surfaces))
    return system, surface


def primitive_cases(scale: float = 1.0) -> list[tuple[str, str, str]]:
    """(name, source spec, destination spec) of the six primitive morphs of thesis §4.4.

    At scale 1 every destination holds 2198-2231 size-1 particles (the README table of
    ``benchmarks/bench_morph.py``); the two spheres stay 5 units apart at every scale.
    """
    def f(x):
        return f"{x * scale:g}"

    gap = f"{15 * scale + 2.5:g}"
    two = f"sphere:radius={f(15)},center=-{gap}/0/0+sphere:radius={f(15)},center={gap}/0/0"
    big = f"sphere:radius={f(21.3)}"
    tor = f"torus:major={f(18)},minor={f(8)}"
    return [
        ("sphere -> two spheres", f"sphere:radius={f(21.2)}", two),
        ("two spheres -> sphere", two, f"sphere:radius={f(21.2)}"),
        ("sphere -> torus", big, tor),
        ("torus -> sphere", tor, big),
        ("torus -> two spheres", tor, two),
        ("small sphere -> bigger torus", f"sphere:radius={f(12)}", tor),
    ]


MERGED = "-merged"
"""Suffix of a :func:`real_shape` name for its heterogeneous merge (:func:`merged`)."""


def merged(system: ParticleSystem) -> ParticleSystem:
    """The §7.1 merge of a real shape as ``surfels sample --hetero 0.25`` makes it
    (threshold 0.25, 20 settling steps under the coverage constraint)."""
    from ..hetero import heterogeneous_stage

    return heterogeneous_stage(system, 0.25, 20)


def real_shape(name: str, scale: float = 1.0):
    """A real surface as particles: ``"brain"`` (nilearn's MNI152 brain at 2 mm, iso 0.5),
    ``"anatomical"`` (nibabel's anatomical.nii, Otsu iso: the head slab as thresholded,
    cut open by the volume's faces, with its specks and inner bubbles),
    ``"anatomical-closed"`` (the same, only its largest object, pockets filled and closed
    at the border: :func:`surfels.volume.largest_object`), a scanned mesh of
    :data:`surfels.datasets.SCANNED_MESHES` (``"bunny"``, ``"bone"``, ``"cow"``), or any
    of these with ``"-merged"`` appended: heterogeneous, merged by §7.1 at threshold 0.25
    and settled 20 steps under the coverage constraint, as ``surfels sample --hetero 0.25``
    makes it (``"bunny-merged"``: 2,076 particles of sizes 1-3 for the bunny's 8,433).

    At scale 1 the brain has ~9,000 particles (size 1.2 voxels) and the bunny ~8,000;
    the particle size grows as 1 / sqrt(scale) so the count follows ``scale``. Volumes
    settle 10 steps on their iso-surface, meshes 20 on the mesh.

    Returns:
        ParticleSystem (model units, smallest size 1).
    """
    from .. import datasets
    from ..sampling import sample_mesh
    from ..volume import sample_volume

    if not (np.isfinite(scale) and scale > 0):
        raise ValidationError(f"scale must be > 0, got {scale}")
    if isinstance(name, str) and name.endswith(MERGED):
        return merged(real_shape(name[:-len(MERGED)], scale))
    k = 1.0 / np.sqrt(scale)
    if name == "brain":
        return sample_volume(datasets.mni_brain(2.0), size=1.2 * k, iterations=10, iso=0.5)
    if name in ("anatomical", "anatomical-closed"):
        return sample_volume(datasets.anatomical(), size=0.55 * k, iterations=10,
                             largest=name == "anatomical-closed")
    sizes = {"bunny": 0.163, "bone": 0.008, "cow": 0.012}
    if name not in sizes:
        raise ValidationError(f"unknown real shape {name!r}; use brain, anatomical, "
                              f"anatomical-closed, {', '.join(sizes)} (each may end in -merged)")
    return sample_mesh(datasets.scanned_mesh(name), size=sizes[name] * k, iterations=20)


def real_cases() -> list[tuple[str, str, str]]:
    """(name, source, destination) of the real-shape morphs: a name of :func:`real_shape`
    or a primitive spec sized to the real shape (``"sphere"``: radius 0.6 x the shape's
    RMS radius about its centroid, centered at the origin)."""
    return [
        ("sphere -> MNI brain", "sphere", "brain"),
        ("MNI brain -> sphere", "brain", "sphere"),
        ("sphere -> bunny (scan)", "sphere", "bunny"),
        ("anatomical.nii -> bunny", "anatomical", "bunny"),
        ("anatomical.nii, closed -> bunny", "anatomical-closed", "bunny"),
        ("sphere -> bunny, merged (§7.1)", "sphere", "bunny-merged"),
        ("bunny (scan) -> sphere", "bunny", "sphere"),
        ("MNI brain -> bunny", "brain", "bunny"),
    ]


def untuned_cases() -> list[tuple[str, str, str]]:
    """(name, source, destination) of real-shape morphs no default was tuned on (README
    "Real pairs not tuned on"): the check that a change to the morph holds beyond the
    :func:`real_cases` rows, on pymeshlab's scanned bone and cow as well."""
    return [
        ("sphere -> cow", "sphere", "cow"),
        ("cow -> sphere", "cow", "sphere"),
        ("sphere -> bone", "sphere", "bone"),
        ("bone -> bunny", "bone", "bunny"),
        ("bunny -> bone", "bunny", "bone"),
        ("cow -> bunny", "cow", "bunny"),
        ("MNI brain -> cow", "brain", "cow"),
        ("anatomical.nii, closed -> cow", "anatomical-closed", "cow"),
    ]


def case_shapes(source: str, destination: str, scale: float = 1.0) -> dict:
    """The systems of a :func:`real_cases` (or :func:`untuned_cases`) row by name, each
    real shape sampled once.

    ``"sphere"`` is :func:`sphere_for` the row's real shape, its homogeneous sampling for
    a merged one (so sphere -> bunny and sphere -> bunny-merged start from one sphere).

    Returns:
        dict name -> ParticleSystem for both names.
    """
    out, base = {}, None
    for name in dict.fromkeys((source, destination)):
        if name == "sphere":
            continue
        plain = name[:-len(MERGED)] if name.endswith(MERGED) else name
        base = real_shape(plain, scale)
        out[name] = merged(base) if name != plain else base
    if base is None:
        raise ValidationError("a real case needs a real shape on one side")
    out.setdefault("sphere", sphere_for(base))
    return out


def sphere_for(system: ParticleSystem, factor: float = 0.6) -> ParticleSystem:
    """A sphere at the origin of radius ``factor`` x the RMS radius of ``system``."""
    from .. import shapes

    x = system.positions - system.positions.mean(axis=0)
    return shapes.sphere(factor * float(np.sqrt(np.mean(np.sum(x * x, axis=1)))))
