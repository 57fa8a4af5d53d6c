"""``surfels demo``: the thesis' two showcase morphs, end to end (thesis §4.4, §9).

A sphere becomes a torus (genus 0 -> 1), a torus becomes two spheres (one piece ->
two) and a sphere becomes the surface of nibabel's bundled brain MR (real data, README
"Real shapes"), with no user input: automatic macro alignment and seeds. For each morph the
demo writes the particle frames, the final mesh (OBJ, thesis §8.1) and an MP4 seen
through one camera fitted to every frame, and reports how close the final frame is
to the analytic destination surface.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from .errors import ValidationError

DEFAULT_SCALE = 0.4
"""Shape scale of the demo: the morph benchmark's shapes (issue 6) x 0.4, ~350 particles."""


def demo_morphs(scale: float = DEFAULT_SCALE) -> list[tuple[str, str, str]]:
    """(name, source spec, destination spec) of the two demo morphs at a scale."""
    def f(x):
        return f"{x * scale:g}"

    gap = f"{15 * scale + 2.5:g}"
    two = f"sphere:radius={f(15)},center=-{gap}/0/0+sphere:radius={f(15)},center={gap}/0/0"
    tor = f"torus:major={f(18)},minor={f(8)}"
    return [("sphere_to_torus", f"sphere:radius={f(21.3)}", tor),
            ("torus_to_two_spheres", tor, two),
            ("sphere_to_mr_brain", "sphere", "real:anatomical")]


def _shapes(src_spec: str, dst_spec: str, scale: float):
    """Source, destination and analytic surface (None for a real shape) of a demo morph.

    ``real:NAME`` is :func:`surfels.morph.specs.real_shape` at ~1,000 particles for the
    default scale (growing with scale^2, as the primitives do); its source ``sphere`` is
    ``specs.sphere_for`` the real shape.
    """
    from .morph.specs import parse_shape, real_shape, sphere_for

    if dst_spec.startswith("real:"):
        dst = real_shape(dst_spec[5:], 0.1 * (scale / DEFAULT_SCALE) ** 2)
        return sphere_for(dst), dst, None
    src, _ = parse_shape(src_spec)
    dst, surface = parse_shape(dst_spec)
    return src, dst, surface


@dataclass
class DemoMorph:
    """What one demo morph wrote and how well it did.

    Attributes:
        name: the morph's name (also its folder and file stems).
        source, destination: the shape specs.
        source_n, destination_n, final_n: particle counts.
        iterations: iterations run; converged: whether the convergence test passed.
        seconds: wall time of the morph, rendering, meshing and writing.
        mean, max, hole: final frame vs the analytic destination surface (vs the
            destination's particles for the real shape), in r(1,1): mean / max distance
            of the particles to it, largest gap on it.
        components, destination_components: connected pieces of the final frame and of
            the destination.
        frames: the particle frames written (frame 0 is the source).
        mesh: the OBJ of the final frame; mesh_faces its triangle count;
            mesh_genus the genus of each of its pieces.
        video: the MP4.
    """

    name: str
    source: str
    destination: str
    source_n: int = 0
    destination_n: int = 0
    final_n: int = 0
    iterations: int = 0
    converged: bool = False
    seconds: float = 0.0
    mean: float = float("nan")
    max: float = float("nan")
    hole: float = float("nan")
    components: int = 0
    destination_components: int = 0
    frames: list = field(default_factory=list)
    mesh: Path | None = None
    mesh_faces: int = 0
    mesh_genus: tuple = ()
    video: Path | None = None

    def summary(self) -> str:
        """One line of figures."""
        return (f"{self.name}: {self.source_n} -> {self.final_n} particles (destination "
                f"{self.destination_n}), {self.iterations} iterations"
                f"{' (converged)' if self.converged else ''}, mean distance {self.mean:.3f} "
                f"max {self.max:.2f} hole {self.hole:.2f} r(1,1), {self.components} piece(s) "
                f"(destination {self.destination_components}), mesh {self.mesh_faces} faces "
                f"genus {' '.join('-' if g != g else f'{g:g}' for g in self.mesh_genus)}, "
                f"{self.seconds:.1f} s")


def run_demo(out_dir="surfels-demo", scale: float = DEFAULT_SCALE, every: int = 10,
             max_iterations: int = 2500, size=(640, 480), fps: float = 24.0,
             progress=None) -> list[DemoMorph]:
    """Run the demo morphs and write their frames, meshes and videos under ``out_dir``.

    Writes, for each morph NAME: ``out_dir/NAME/frame_NNNN.ply`` (and ``final.ply``),
    ``out_dir/NAME.obj`` and ``out_dir/NAME.mp4``.

    Args:
        out_dir: the output folder (created).
        scale: shape scale (particle count grows with its square).
        every: write a frame every this many iterations.
        max_iterations: stop a morph that has not converged by then.
        size: video size (width, height) in pixels.
        fps: video frames per second.
        progress: callable(name, stage, done, total) for progress display; stage is
            "morph" or "render".

    Returns:
        One DemoMorph per morph.
    """
    from .mesh import save_mesh, triangulate
    from .morph import Morph
    from .morph.metrics import component_count, particle_surface_report, surface_report
    from .render import render_animation

    if not (scale > 0):
        raise ValidationError(f"scale must be > 0, got {scale}")
    if int(every) != every or every < 1:
        raise ValidationError(f"every must be a whole number >= 1, got {every}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValidationError(f"{out} exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    results = []
    for name, src_spec, dst_spec in demo_morphs(scale):
        t0 = time.perf_counter()
        src, dst, surface = _shapes(src_spec, dst_spec, scale)
        m = Morph(src, dst, max_iterations=max_iterations)
        cb = None
        if progress is not None:
            def cb(k, _m, name=name):
                progress(name, "morph", k, max_iterations)
        res = m.run(max_iterations=max_iterations, every=int(every), out_dir=out / name,
                    base="frame", callback=cb)
        rep = (surface_report(res.final, surface, dst.n, component_count(dst)) if surface is not None
               else particle_surface_report(res.final, dst))
        mesh = triangulate(res.final)
        mesh_path = save_mesh(mesh, out / f"{name}.obj")
        rcb = None
        if progress is not None:
            def rcb(d, n, name=name):
                progress(name, "render", d, n)
        video = render_animation(res.frames, out / f"{name}.mp4", size=size, fps=fps,
                                 progress=rcb)
        q = mesh.quality()
        results.append(DemoMorph(
            name=name, source=src_spec, destination=dst_spec, source_n=src.n,
            destination_n=dst.n, final_n=res.final.n, iterations=res.iterations,
            converged=res.converged, seconds=time.perf_counter() - t0, mean=rep["mean"],
            max=rep["max"], hole=rep["hole"], components=rep["components"],
            destination_components=component_count(dst), frames=list(res.frames),
            mesh=Path(mesh_path), mesh_faces=int(mesh.n_faces),
            mesh_genus=tuple(q.genus_per_component), video=Path(video)))
    return results


__all__ = ["DEFAULT_SCALE", "DemoMorph", "demo_morphs", "run_demo"]
